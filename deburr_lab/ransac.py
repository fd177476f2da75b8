"""Adaptive RANSAC/MSAC for boundary curves, sequential two-line (corner) fits and tracking.

The loop is the paper's (2.2, step 2): draw a random minimal sample, fit the model, count the points
whose orthogonal distance is below the threshold, keep the best model and stop after
``t_max = log(1 - P) / log(1 - r**n)`` hypotheses, where ``r`` is the inlier ratio of the best model
so far (Fischler & Bolles 1981; Hartley & Zisserman 2004, sec. 4.7.1). On top of it:

- MSAC scoring (Torr & Zisserman 2000): cost ``sum(min(d**2, t**2))`` instead of the inlier count;
- local optimisation (Chum et al. 2003): each new best model is refitted by least squares on its
  inliers and kept when that lowers the cost;
- degenerate samples (coincident points, repeated x, collinear circle samples) are counted and skipped;
- a cap ``max_trials``, a seedable ``rng``, and a :class:`RansacResult` that says why a fit failed.

Line, polynomial (degree 1-6) and circle run in compiled loops (:mod:`deburr_lab._ransac_kernels`,
numba, cached on disk); every other model of :mod:`deburr_lab.models` runs a batched numpy loop over
the model protocol (``from_sample``, ``residuals``, ``from_estimate``).
"""
import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError

__all__ = [
    "max_trials_for", "estimate_threshold", "RansacResult", "ransac", "CornerResult", "fit_corner",
    "HeadTailResult", "fit_head_tail", "Tracker", "TrackResult", "track", "THRESHOLD_FLOOR",
]

# Smallest automatic threshold, mm: about the repeatability of an LJ-X8080-class sensor (2-3 um),
# so noise-free synthetic data still gets a usable inlier band.
THRESHOLD_FLOOR = 0.003
# Automatic threshold = this many robust noise sigmas (chi-square 1 dof: 3 sigma keeps 99.7 %).
THRESHOLD_SIGMAS = 3.0
# Local-optimisation rounds per new best model (rarely more than two improve).
LO_STEPS = 3
# The numpy path (ellipse, superellipse) refits up to this many times while the cost drops: a
# superellipse hypothesis from six points covers part of the arc, and its inlier band widens
# refit by refit (3 refits left 3 of 40 seeded profiles > 5 um off the truth, 10 refits none).
LO_STEPS_NUMPY = 10
# Automatic threshold: when the first fit keeps fewer than this fraction of the points, its
# threshold is taken to be below the data's scatter and is widened (at most MAX_WIDENINGS times).
# 0.35 sits well under the 50 %-outlier design point, so seeded synthetic profiles (<= 50 %
# outliers) never trigger it; real SICK rows with a 3 um first guess keep 5-30 %.
MIN_INLIER_FRACTION = 0.35
MAX_WIDENINGS = 3

_KERNEL_FAMILIES = {"line": (0, 1), "circle": (2, 0)}
_KERNEL_FAMILIES.update({f"poly{d}": (1, d) for d in range(1, 7)})


def max_trials_for(probability, inlier_ratio, sample_size):
    """Number of RANSAC hypotheses needed to draw one all-inlier sample with probability P.

    ``t_max = ceil(log(1 - P) / log(1 - r**n))`` (Hartley & Zisserman 2004, eq. 4.18 and Table 4.3).

    Parameters
    ----------
    probability : float
        P in [0, 1].
    inlier_ratio : float
        r in [0, 1].
    sample_size : int
        n >= 1, the minimal sample size.

    Returns
    -------
    int
        At least 1. ``sys.maxsize`` stands for "unbounded" (P = 1 with r < 1, or r = 0).

    Examples
    --------
    >>> max_trials_for(0.99, 0.5, 8)
    1177
    >>> max_trials_for(0.99, 1.0, 2)
    1
    """
    import sys

    p = float(probability)
    r = float(inlier_ratio)
    if not (0.0 <= p <= 1.0) or not (0.0 <= r <= 1.0):
        raise DataError(None, f"probability and inlier_ratio must lie in [0, 1], got {p}, {r}")
    if int(sample_size) != sample_size or sample_size < 1:
        raise DataError(None, f"sample_size must be a positive integer, got {sample_size!r}")
    if r >= 1.0 or p <= 0.0:
        return 1
    if r <= 0.0 or p >= 1.0:
        return sys.maxsize
    den = math.log1p(-(r ** int(sample_size)))
    if den == 0.0:
        return sys.maxsize
    return max(1, math.ceil(math.log1p(-p) / den))


# The q-quantile of |N(0, 1)| is Phi^-1((1 + q) / 2); q = 0.1 gives 0.12566.
_NOISE_QUANTILE = 0.1
_ABS_NORMAL_Q = 0.12566134685507402


def estimate_threshold(points, sigmas=THRESHOLD_SIGMAS, floor=THRESHOLD_FLOOR):
    """First-guess inlier threshold from the raw profile, mm: ``max(sigmas * sigma_hat, floor)``.

    ``sigma_hat`` comes from second differences of z along x: for white noise of std sigma,
    ``z[i-1] - 2 z[i] + z[i+1]`` has std ``sqrt(6) sigma``, and smooth curves sampled every ~10 um
    add almost nothing. Outliers scattered among the points spoil most triples (3 per outlier),
    so instead of the median the 10 % quantile of ``|d2|`` is used (``/ 0.12566``, the 10 %
    quantile of ``|N(0, 1)|``); with heavy contamination it still overestimates, which
    :func:`ransac` corrects from the inliers' residuals (see there).

    Parameters
    ----------
    points : (N, 2) float array
        Profile points (x, z), mm.
    sigmas, floor : float
        Multiplier and lower bound (mm).

    Returns
    -------
    float
    """
    pts = np.asarray(points, dtype=float)
    if pts.shape[0] < 5:
        return float(floor)
    x = pts[:, 0]
    z = pts[:, 1]
    if np.any(x[1:] < x[:-1]):
        z = z[np.argsort(x, kind="stable")]
    d2 = np.abs(z[:-2] - 2.0 * z[1:-1] + z[2:])
    k = int(_NOISE_QUANTILE * (d2.shape[0] - 1))
    sigma = float(np.partition(d2, k)[k]) / _ABS_NORMAL_Q / math.sqrt(6.0)
    return float(max(sigmas * sigma, floor))


def _median(a):
    k = a.shape[0] // 2
    return float(np.partition(a, k)[k])


def _robust_threshold(fit, pts, idx, sigmas=THRESHOLD_SIGMAS, floor=THRESHOLD_FLOOR):
    """``max(sigmas * 1.4826 * MAD(r), floor)`` over the residuals of rows ``idx`` to ``fit.model``."""
    res = np.asarray(fit.model.residuals(_rows(pts, idx)), float)
    sigma = 1.4826 * _median(np.abs(res - _median(res)))
    return max(sigmas * sigma, floor)


def _threshold_from_inliers(fit, pts):
    """Robust threshold over the inliers' orthogonal residuals (at most ~500 of them, a strided
    subsample: the MAD of 500 normal residuals is within ~5 % of the noise, and the threshold only
    needs that)."""
    idx = np.flatnonzero(fit.inliers)
    return _robust_threshold(fit, pts, idx[:: max(1, idx.shape[0] // 500)])


def _threshold_from_all(fit, pts):
    """Robust threshold over every point's residual (strided subsample of ~1,000): robust while
    fewer than half the points are outliers."""
    return _robust_threshold(fit, pts, np.arange(0, pts.shape[0], max(1, pts.shape[0] // 1000)))


@dataclass(frozen=True, repr=False)
class RansacResult:
    """Outcome of :func:`ransac`; falsy when the fit failed.

    Attributes
    ----------
    model : CurveModel or None
        Best model (None when no hypothesis survived).
    inliers : (N,) bool
        Points within ``threshold`` of ``model``.
    iterations : int
        Hypotheses drawn (including degenerate ones and the initial model).
    t_max : int
        Hypotheses the stopping rule asked for when the loop ended (capped by ``max_trials``).
    score : float
        Cost of the model, lower is better: MSAC ``sum(min(d**2, t**2))`` (mm**2), or the number of
        outliers for ``scoring="ransac"``.
    success : bool
    reason : str or None
        Why it failed ("too few points", "all samples degenerate", "too few inliers", ...).
    threshold : float
        Inlier distance used, mm.
    n_inliers : int
    trials_degenerate : int
        Degenerate minimal samples skipped.
    refits : int
        Least-squares refits run by the local optimisation.
    """

    model: object
    inliers: np.ndarray
    iterations: int
    t_max: int
    score: float
    success: bool
    reason: str | None
    threshold: float
    n_inliers: int
    trials_degenerate: int = 0
    refits: int = 0
    scoring: str = "msac"
    extra: dict = field(default_factory=dict)

    def __bool__(self):
        return bool(self.success)

    @property
    def inlier_ratio(self):
        n = self.inliers.shape[0]
        return self.n_inliers / n if n else 0.0

    def __repr__(self):
        name = getattr(self.model, "name", None)
        state = "ok" if self.success else f"failed: {self.reason}"
        return (f"RansacResult({name}, {state}, inliers={self.n_inliers}/{self.inliers.shape[0]}, "
                f"iterations={self.iterations}, t_max={self.t_max}, score={self.score:.4g}, "
                f"threshold={self.threshold:.4g})")

    def to_dict(self):
        params = self.model.params if self.model is not None else None
        return {
            "model": getattr(self.model, "name", None),
            "params": None if params is None else {k: float(v) for k, v in params.items()},
            "n_points": int(self.inliers.shape[0]), "n_inliers": int(self.n_inliers),
            "iterations": int(self.iterations), "t_max": int(self.t_max),
            "score": float(self.score), "success": bool(self.success), "reason": self.reason,
            "threshold": float(self.threshold), "trials_degenerate": int(self.trials_degenerate),
            "refits": int(self.refits), "scoring": self.scoring,
        }


def _model_class(model):
    from deburr_lab import models

    if isinstance(model, str):
        return models.get_model(model)
    if isinstance(model, type):
        return model
    return type(model)


def _model_name(model):
    if isinstance(model, str):
        return model
    return getattr(model, "name", None)


def _check_points(points):
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise DataError(None, f"points must be an (N, 2) array of (x, z), got shape {pts.shape}")
    return pts


def _rng_seed(rng):
    """Seed of the compiled sampler: an int seeds it directly (building a Generator costs
    ~10 us, as much as a tracked fit); a Generator gives one draw; None fresh entropy."""
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return int(rng) % 2**32, None
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    return int(gen.bit_generator.random_raw() & 0xFFFFFFFF), gen


def _failure(cls, n, iterations, t_max, threshold, reason, scoring, degenerate=0, model=None,
             inliers=None, n_inliers=0, score=math.inf, refits=0):
    mask = np.zeros(n, bool) if inliers is None else inliers
    return RansacResult(model=model, inliers=mask, iterations=int(iterations), t_max=int(t_max),
                        score=float(score), success=False, reason=reason, threshold=float(threshold),
                        n_inliers=int(n_inliers), trials_degenerate=int(degenerate),
                        refits=int(refits), scoring=scoring)


def _kernel_params(family, deg, w):
    """Absolute kernel parameters -> the models' named parameters."""
    if family == 0:
        a, b, c = float(w[0]), float(w[1]), float(w[2])
        if b < 0.0 or (b == 0.0 and a < 0.0):
            a, b, c = -a, -b, -c
        return {"phi": math.atan2(b, a), "rho": c}
    if family == 2:
        return {"xc": float(w[0]), "zc": float(w[1]), "r": float(w[2])}
    out = {"x0": float(w[deg + 1])}
    out.update({f"a{k}": float(w[k]) for k in range(deg + 1)})
    return out


_MODEL_CLASSES = {}


def _build_model(name, family, deg, w):
    """Model object from the kernel's absolute parameters (the constructors, without the
    keyword checks of ``from_params``: the kernel's numbers are finite by construction)."""
    cls = _MODEL_CLASSES.get(name)
    if cls is None:
        from deburr_lab import models

        cls = _MODEL_CLASSES[name] = models.get_model(name)
    if family == 0:
        a, b, c = w[:3].tolist()
        model = cls(math.atan2(b, a), c)
    elif family == 2:
        model = cls(*w[:3].tolist())
    else:
        model = cls(float(w[deg + 1]), w[: deg + 1], 1.0)
    # The kernel's own parameter vector: a tracker passes it back as ``init`` without going
    # through the named parameters (see _kernel_vector).
    model._kernel_vector = w[: deg + 2] if family == 1 else w[:3]
    return model


def _kernel_vector(family, deg, model):
    """A model of the family -> absolute kernel parameters (the layout ``run`` returns)."""
    cached = getattr(model, "_kernel_vector", None)
    if cached is not None:
        return cached
    p = model.params
    if family == 0:
        return np.array([math.cos(p["phi"]), math.sin(p["phi"]), p["rho"]])
    if family == 2:
        return np.array([p["xc"], p["zc"], p["r"]])
    return np.array([p[f"a{k}"] for k in range(deg + 1)] + [p["x0"]], dtype=np.float64)


_KERNELS = None
_NO_INIT = np.zeros(1)


def _kernels():
    global _KERNELS
    from deburr_lab import _ransac_kernels

    _KERNELS = _ransac_kernels
    return _ransac_kernels


def ransac(points, model, *, threshold=None, probability=0.99, max_trials=10_000, scoring="msac",
           refine=True, rng=None, initial=None, batch_size=64, sample=None, min_inliers=None):
    """Fit a curve model robustly: adaptive RANSAC/MSAC with local optimisation.

    Parameters
    ----------
    points : (N, 2) float array
        Profile points (x, z), mm, all finite (drop dropouts first).
    model : str or CurveModel class
        A name of :data:`deburr_lab.models.MODELS` ("line", "poly4", "circle", "ellipse", ...) or a class.
    threshold : float, optional
        Inlier distance, mm (orthogonal). None: two stages, a first guess from the raw points
        (:func:`estimate_threshold`: 3 sigmas from the 10 % quantile of second differences), then
        ``3 * 1.4826 * MAD`` of the first fit's inlier residuals; refit when that differs by more
        than 25 %. Never below :data:`THRESHOLD_FLOOR` (3 um).
    probability : float
        P, the wanted probability of drawing at least one all-inlier sample.
    max_trials : int
        Cap on hypotheses.
    scoring : {"msac", "ransac"}
        Truncated quadratic cost, or the paper's plain inlier count.
    refine : bool
        Least-squares refit on the inliers of each new best model (local optimisation).
    rng : numpy.random.Generator or int, optional
    initial : CurveModel, optional
        A previous model (tracking): scored first, and samples are drawn from its inliers.
    batch_size : int
        Hypotheses drawn and scored together on the numpy path (ellipse, superellipse, corner, ...).
    sample : {"spread", "uniform"}, optional
        "spread" keeps minimal samples apart along x (default for polynomials, whose minimal
        interpolants explode between clustered points); "uniform" is plain random sampling.
    min_inliers : int, optional
        Fewer inliers than this is a failure; default ``max(2 * min_samples, 5)``.

    Returns
    -------
    RansacResult
        Falsy on failure, with ``reason``.

    Raises
    ------
    DataError
        Points not an (N, 2) array or not finite; bad options.
    """
    pts = _check_points(points)
    if scoring not in ("msac", "ransac"):
        raise DataError(None, f"scoring must be 'msac' or 'ransac', got {scoring!r}")
    if not (0.0 < probability < 1.0):
        raise DataError(None, f"probability must lie in (0, 1), got {probability!r}")
    max_trials = int(max_trials)
    if max_trials < 1:
        raise DataError(None, f"max_trials must be >= 1, got {max_trials}")
    name = _model_name(model)
    n = pts.shape[0]
    if threshold is None:
        # Two stages: a first guess from the raw points, then 3 robust sigmas of the first fit's
        # inlier residuals; refit (from the first model) when that differs by more than 25 %.
        if not np.isfinite(pts).all():
            raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
        kw = dict(probability=probability, max_trials=max_trials, scoring=scoring, refine=refine,
                  batch_size=batch_size, sample=sample, min_inliers=min_inliers)
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        t0 = estimate_threshold(pts)
        first = ransac(pts, model, threshold=t0, rng=gen, initial=initial, **kw)
        if not first:
            return first
        t1 = _threshold_from_inliers(first, pts)
        for _ in range(MAX_WIDENINGS):
            # Far fewer inliers than the 50 % design point: the first guess sits below the data's
            # real scatter (surface texture, quantised heights: real SICK rows give sigma_hat ~ 0
            # from second differences). Widen to 3 robust sigmas of *all* residuals to the current
            # model (a breakdown point of 50 %), refit, and repeat while that still holds.
            if first.n_inliers >= MIN_INLIER_FRACTION * n:
                break
            t1 = max(t1, _threshold_from_all(first, pts))
            wider = ransac(pts, model, threshold=t1, rng=gen, initial=first.model, **kw)
            if not wider:
                break
            first = wider
            t1 = max(_threshold_from_inliers(first, pts), first.threshold)
        if abs(t1 - first.threshold) <= 0.25 * first.threshold:
            return first
        second = ransac(pts, model, threshold=t1, rng=gen, initial=first.model, **kw)
        return second if second else first
    threshold = float(threshold)
    if not threshold > 0.0:
        raise DataError(None, f"threshold must be > 0 mm, got {threshold!r}")
    if name in _KERNEL_FAMILIES:
        family, deg = _KERNEL_FAMILIES[name]
        return _ransac_kernel(pts, name, family, deg, threshold, probability, max_trials, scoring,
                              refine, rng, initial, sample, min_inliers)
    if not np.isfinite(pts).all():
        raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
    return _ransac_numpy(pts, _model_class(model), threshold, probability, max_trials, scoring,
                         refine, rng, initial, batch_size, sample, min_inliers)


def _min_inliers(min_inliers, ns):
    return max(2 * ns, 5) if min_inliers is None else int(min_inliers)


def _fitted_model(name, family, deg, w, n_inl, pts, mask):
    """The model of a kernel result ``w`` with the extent its inliers cover (x range; a line's
    t range; a circle's arc) for evaluate()."""
    fitted = _build_model(name, family, deg, w)
    if n_inl:
        if family == 2:
            xlo, xhi, _, _, arc_ok, a0, a1 = w[3:10].tolist()
            fitted.x_range = (xlo, xhi)
            if hasattr(fitted, "_fit_arc"):
                # The arc the inliers cover, from the kernel when it could tell.
                if arc_ok > 0.0:
                    fitted.arc = (a0, a1)
                else:
                    fitted._fit_arc(pts[mask])
        else:
            xlo, xhi, zlo, zhi = w[-4:].tolist()
            fitted.x_range = (xlo, xhi)
            if family == 0:
                # Extent along the line: t = x sin(phi) - z cos(phi) at the inliers' two x ends.
                sp, cp = math.sin(fitted.phi), math.cos(fitted.phi)
                t0, t1 = xlo * sp - zlo * cp, xhi * sp - zhi * cp
                fitted.t_range = (t0, t1) if t0 <= t1 else (t1, t0)
    return fitted


def _ransac_kernel(pts, name, family, deg, threshold, probability, max_trials, scoring, refine, rng,
                   initial, sample, min_inliers):
    ns = 2 if family == 0 else (3 if family == 2 else deg + 1)
    n = pts.shape[0]
    if n < ns:
        return _failure(None, n, 0, 0, threshold,
                        f"too few points ({n} < {ns} needed for a {name} sample)", scoring)
    K = _KERNELS or _kernels()
    spread = (family == 1) if sample is None else (sample == "spread")
    if initial is not None:
        if getattr(initial, "name", None) != name:
            raise DataError(None, f"initial model is a {getattr(initial, 'name', initial)!r}, "
                                  f"not a {name!r}")
        init = _kernel_vector(family, deg, initial)
        has_init = True
    else:
        init = _NO_INIT
        has_init = False
    seed, _ = _rng_seed(rng)
    mask = np.empty(n, np.bool_)
    status, w, iters, t_max, cost, n_inl, n_degen, n_refits = K.run(
        family, np.ascontiguousarray(pts), deg, threshold, math.log1p(-probability), max_trials,
        scoring == "msac", bool(refine), seed, spread, init, has_init, LO_STEPS, mask)
    if status == K.NOT_FINITE:
        raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
    if not math.isfinite(cost) or (n_inl == 0 and n_degen >= iters):
        return _failure(None, n, iters, t_max, threshold, "all samples degenerate", scoring, n_degen)
    fitted = _fitted_model(name, family, deg, w, n_inl, pts, mask)
    need = _min_inliers(min_inliers, ns)
    if n_inl < need:
        return _failure(None, n, iters, t_max, threshold,
                        f"too few inliers ({n_inl} < {need})", scoring, n_degen, model=fitted,
                        inliers=mask, n_inliers=n_inl, score=cost, refits=n_refits)
    return _ok_result(fitted, mask, iters, t_max, cost, threshold, n_inl, n_degen, n_refits,
                      scoring)


def _ok_result(model, mask, iters, t_max, cost, threshold, n_inl, n_degen, n_refits, scoring):
    """A successful :class:`RansacResult`, built without the frozen dataclass's per-field
    ``object.__setattr__`` (2 us, a tenth of a tracked fit): the same instance state."""
    res = object.__new__(RansacResult)
    res.__dict__.update(model=model, inliers=mask, iterations=iters, t_max=t_max, score=cost,
                        success=True, reason=None, threshold=threshold, n_inliers=n_inl,
                        trials_degenerate=n_degen, refits=n_refits, scoring=scoring, extra={})
    return res


def _cost_of(res, t2, msac):
    d2 = res * res
    inl = d2 < t2
    if msac:
        return np.where(inl, d2, t2).sum(axis=-1), inl
    return (~inl).sum(axis=-1).astype(float), inl


def _ransac_numpy(pts, cls, threshold, probability, max_trials, scoring, refine, rng, initial,
                  batch_size, sample, min_inliers):
    """Batched loop over the model protocol: hypotheses of a batch are scored in one array operation."""
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = pts.shape[0]
    ns = int(cls.min_samples)
    name = getattr(cls, "name", cls.__name__)
    if n < ns:
        return _failure(None, n, 0, 0, threshold,
                        f"too few points ({n} < {ns} needed for a {name} sample)", scoring)
    t2 = threshold * threshold
    msac = scoring == "msac"
    spread = bool(sample == "spread")
    order = np.argsort(pts[:, 0], kind="stable") if spread else None
    log1mp = math.log1p(-probability)
    best, best_cost, best_mask = None, math.inf, None
    iters, n_degen, n_refits = 0, 0, 0
    t_max = max_trials
    pool = None

    def t_for(ratio, size):
        return min(max_trials, max_trials_for(probability, ratio, size))

    def improve(model, cost, mask):
        nonlocal n_refits
        if not refine:
            return model, cost, mask
        for _ in range(LO_STEPS_NUMPY):
            if mask.sum() < ns:
                break
            cand = cls.from_estimate(pts[mask])
            if not cand:
                break
            n_refits += 1
            c, m = _cost_of(np.asarray(cand.residuals(pts), float), t2, msac)
            if c < cost:
                model, cost, mask = cand, float(c), m
            else:
                break
        return model, cost, mask

    if initial is not None:
        iters = 1
        c, m = _cost_of(np.asarray(initial.residuals(pts), float), t2, msac)
        best, best_cost, best_mask = initial, float(c), m
        best, best_cost, best_mask = improve(best, best_cost, best_mask)
        if m.sum() >= ns:
            pool = np.flatnonzero(m)
            ratio = np.count_nonzero(best_mask[pool]) / pool.size
            t_max = min(max_trials, iters + t_for(ratio, ns))
        else:
            t_max = min(max_trials, iters + t_for(best_mask.mean(), ns))
    source = pool if pool is not None else (order if spread else np.arange(n))
    while iters < t_max:
        b = int(min(batch_size, t_max - iters))
        idx = np.stack([gen.choice(source.size, ns, replace=False) for _ in range(b)])
        if spread or pool is not None:
            idx = np.sort(idx, axis=1)
        idx = source[idx]
        hyps = []
        for row in idx:
            h = cls.from_sample(pts[row])
            hyps.append(h if h else None)
        ok = [h for h in hyps if h is not None]
        if ok:
            res = np.stack([np.asarray(h.residuals(pts), float) for h in ok])
            costs, masks = _cost_of(res, t2, msac)
        j = 0
        for h in hyps:
            if iters >= t_max:
                break
            iters += 1
            if h is None:
                n_degen += 1
                continue
            c, m = float(costs[j]), masks[j]
            j += 1
            if c < best_cost:
                best, best_cost, best_mask = improve(h, c, m)
                if pool is None:
                    t_max = min(max_trials, t_for(best_mask.mean(), ns))
    if best is None:
        return _failure(None, n, iters, t_max, threshold, "all samples degenerate", scoring, n_degen)
    n_inl = int(np.count_nonzero(best_mask))
    need = _min_inliers(min_inliers, ns)
    if n_inl < need:
        return _failure(None, n, iters, t_max, threshold, f"too few inliers ({n_inl} < {need})",
                        scoring, n_degen, model=best, inliers=best_mask, n_inliers=n_inl,
                        score=best_cost, refits=n_refits)
    return RansacResult(model=best, inliers=best_mask, iterations=iters, t_max=int(t_max),
                        score=float(best_cost), success=True, reason=None, threshold=threshold,
                        n_inliers=n_inl, trials_degenerate=n_degen, refits=n_refits, scoring=scoring)


# --------------------------------------------------------------------------------------------
# Sequential multi-model fitting: the two-line processed edge (paper Fig. 13) and head/tail splits.

# A second face whose inliers lie this much inside the first face's x-span is a ghost (multipath
# clutter under the first face, or the first face found again at an offset).
CORNER_MAX_X_OVERLAP = 0.2
# Faces closer than this in angle (|sin|) do not make a corner.
CORNER_MIN_SIN = 0.05
# A candidate face is clutter when a line above it holds >= 30 % as many points and spans >= 50 %
# of its x-span (burrs above a real face are local bumps: they never span half a face).
CORNER_TOP_FRACTION = 0.3
CORNER_TOP_COVER = 0.5
# Fraction of a face's inliers that must lie on one side of the vertex (a ray, not a line).
CORNER_RAY_FRACTION = 0.9


@dataclass(frozen=True, repr=False)
class CornerResult:
    """Outcome of :func:`fit_corner`; falsy when no valid corner was found.

    Attributes
    ----------
    model : models.Corner or None
        Vertex and the directions of the two rays (towards each face's points).
    lines : tuple of (models.Line, models.Line) or ()
        The two faces, in the order they were fitted.
    fits : tuple of RansacResult
        The RANSAC results of the two faces (the second on the points left by the first).
    inliers1, inliers2 : (N,) bool
        Points of face 1 and face 2 (disjoint).
    corner : (2,) float
        The vertex (intersection of the two lines); NaN on failure.
    corner_cov : (2, 2) float
        Covariance of the vertex, mm**2, propagated from the two lines' least-squares covariances.
    success : bool
    reason : str or None
    threshold : float
    rejected : tuple of str
        Why second-face candidates were turned down (ghost / clutter lines, parallel, far vertex).
    iterations : int
        Hypotheses drawn over all RANSAC runs.
    """

    model: object
    lines: tuple
    fits: tuple
    inliers1: np.ndarray
    inliers2: np.ndarray
    corner: np.ndarray
    corner_cov: np.ndarray
    success: bool
    reason: str | None
    threshold: float
    rejected: tuple = ()
    iterations: int = 0

    def __bool__(self):
        return bool(self.success)

    @property
    def inliers(self):
        """(N,) bool: points of either face."""
        return self.inliers1 | self.inliers2

    @property
    def n_inliers(self):
        return int(np.count_nonzero(self.inliers))

    @property
    def corner_sigma(self):
        """(2,) standard deviations of the vertex, mm."""
        return np.sqrt(np.clip(np.diag(self.corner_cov), 0.0, None))

    def __repr__(self):
        state = "ok" if self.success else f"failed: {self.reason}"
        c = ", ".join(f"{v:.4f}" for v in self.corner)
        return (f"CornerResult({state}, corner=({c}), sigma={self.corner_sigma.max() * 1e3:.2g} um, "
                f"faces={int(self.inliers1.sum())}+{int(self.inliers2.sum())}, "
                f"rejected={len(self.rejected)})")

    def to_dict(self):
        return {
            "model": None if self.model is None else self.model.to_dict(),
            "corner": [float(v) for v in self.corner],
            "corner_cov": [[float(v) for v in row] for row in self.corner_cov],
            "n_face1": int(self.inliers1.sum()), "n_face2": int(self.inliers2.sum()),
            "success": bool(self.success), "reason": self.reason,
            "threshold": float(self.threshold), "rejected": list(self.rejected),
            "iterations": int(self.iterations),
        }


def _rows(a, sel):
    """``a[sel]`` for an (N, 2) array and a boolean or integer selection: ``np.take`` on the
    row indices is ~5x faster than numpy's fancy indexing of a 2-D array (same rows)."""
    sel = np.asarray(sel)
    return np.take(a, np.flatnonzero(sel) if sel.dtype == bool else sel, axis=0)


def _nearest(pts, v):
    """Distance from ``v`` to the nearest of ``pts`` (N, 2), mm (column arithmetic: no (N, 2)
    temporaries)."""
    dx = pts[:, 0] - v[0]
    dz = pts[:, 1] - v[1]
    return math.sqrt(float(np.min(dx * dx + dz * dz)))


def _line_cov_terms(line, pts):
    """Centroid, unit direction, residual variance, n and S_tt of a TLS line's inliers."""
    d = line.direction
    nrm = line.unit_normal
    n = pts.shape[0]
    x = pts[:, 0]
    z = pts[:, 1]
    c = np.array([x.sum() / n, z.sum() / n])
    qx = x - c[0]
    qz = z - c[1]
    # Column arithmetic (no (N, 2) temporaries or matrix-vector products: ~2x faster).
    r = qx * nrm[0] + qz * nrm[1]  # residuals about the centroid: the TLS line passes through it
    t = qx * d[0] + qz * d[1]
    var = float(r @ r) / max(n - 2, 1)
    return c, d, var, n, float(t @ t)


def _vertex_cov(l1, p1, l2, p2, vertex):
    """First-order covariance of the intersection of two TLS lines.

    A line fitted to n points with residual variance s**2 moves along its normal, at a point
    a distance u from its centroid, by e with var(e) = s**2 (1/n + u**2 / S_tt). The vertex solves
    n1 . v = rho1, n2 . v = rho2, so dv = N^-1 (e1, e2) and Cov(v) = N^-1 diag(var e) N^-T.
    """
    var_e = []
    for line, pts in ((l1, p1), (l2, p2)):
        c, d, var, n, stt = _line_cov_terms(line, pts)
        u = float((vertex[0] - c[0]) * d[0] + (vertex[1] - c[1]) * d[1])
        var_e.append(var * (1.0 / n + (u * u / stt if stt > 0 else 0.0)))
    # N^-1 of the 2 x 2 normal matrix in closed form (np.linalg.inv costs more than the fit of
    # a face's covariance terms); columns of N^-1 are g1, g2: Cov = var1 g1 g1^T + var2 g2 g2^T.
    (a, b), (c2, d2) = (float(v) for v in l1.unit_normal), (float(v) for v in l2.unit_normal)
    det = a * d2 - b * c2
    if det == 0.0:
        raise np.linalg.LinAlgError("Singular matrix")
    g1 = (d2 / det, -c2 / det)
    g2 = (-b / det, a / det)
    v1, v2 = var_e
    cxx = v1 * g1[0] * g1[0] + v2 * g2[0] * g2[0]
    cxz = v1 * g1[0] * g1[1] + v2 * g2[0] * g2[1]
    czz = v1 * g1[1] * g1[1] + v2 * g2[1] * g2[1]
    return np.array([[cxx, cxz], [cxz, czz]])


def _thin(a, k=256):
    """Every m-th element so that about k remain: quantiles of a face's inliers from a subsample
    (a strided subsample of a profile keeps its spatial spread; exact order statistics of
    thousands of points cost more than the fit)."""
    step = max(1, a.shape[0] // k)
    return a[::step]


def _ray_angle(line, pts, vertex):
    """Direction angle of the ray from ``vertex`` along ``line`` towards ``pts``; and the fraction
    of pts on that side."""
    d = line.direction
    t = (pts[:, 0] - vertex[0]) * d[0] + (pts[:, 1] - vertex[1]) * d[1]
    side = 1.0 if np.count_nonzero(t >= 0) * 2 >= t.shape[0] else -1.0
    frac = float(np.count_nonzero(t * side > 0)) / max(t.shape[0], 1)
    return math.atan2(side * d[1], side * d[0]), frac


def _span(x):
    """2-98 % range of x (order statistics of a subsample; np.percentile's overhead is larger
    than the whole fit)."""
    t = np.sort(_thin(x))
    m = t.shape[0] - 1
    return float(t[int(0.02 * m)]), float(t[int(math.ceil(0.98 * m))])


def _x_overlap(a, b):
    """Fraction of the x of ``b`` inside the 2-98 % x-span of ``a``."""
    lo, hi = _span(a)
    return float(np.count_nonzero((b >= lo) & (b <= hi))) / max(b.shape[0], 1)


def _fit_corner_reference(points, *, threshold=None, probability=0.99, max_trials=10_000, rng=None,
               max_gap=None, max_candidates=4, min_face=None, refine=True):
    """The numpy implementation of :func:`deburr_lab.corner.fit_corner` (same parameters, guards
    and results; see its docstring), kept as the readable reference that tests/test_corner.py
    checks the compiled one against. ``ransac.fit_corner`` is the compiled one.
    """
    from deburr_lab import models

    pts = _check_points(points)  # (non-finite points: the first ransac call raises)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    n = pts.shape[0]
    min_face = max(10, n // 100) if min_face is None else int(min_face)
    if max_gap is None:
        max_gap = max(2.0, 0.2 * float(np.ptp(pts[:, 0]))) if n else 2.0
    empty = np.zeros(n, bool)
    nan2 = np.full(2, np.nan)

    def fail(reason, thr, fits=(), in1=empty, rejected=(), iters=0):
        return CornerResult(model=None, lines=tuple(f.model for f in fits), fits=tuple(fits),
                            inliers1=in1, inliers2=empty, corner=nan2,
                            corner_cov=np.full((2, 2), np.nan), success=False, reason=reason,
                            threshold=float(thr if thr is not None else np.nan),
                            rejected=tuple(rejected), iterations=iters)

    kw = dict(probability=probability, max_trials=max_trials, refine=refine, min_inliers=min_face)
    fit1 = ransac(pts, "line", threshold=threshold, rng=gen, **kw)
    if not fit1:
        return fail(f"first face: {fit1.reason}", fit1.threshold, iters=fit1.iterations)
    thr = fit1.threshold
    in1 = fit1.inliers
    l1 = fit1.model
    p1 = _rows(pts, in1)
    iters = fit1.iterations
    rejected = []
    remaining = np.flatnonzero(~in1)
    for _ in range(int(max_candidates)):
        if remaining.size < min_face:
            break
        sub = _rows(pts, remaining)
        fit2 = ransac(sub, "line", threshold=thr, rng=gen, **kw)
        iters += fit2.iterations
        if not fit2:
            rejected.append(f"second face: {fit2.reason}")
            break
        l2 = fit2.model
        p2 = _rows(sub, fit2.inliers)
        drop = remaining[fit2.inliers]
        why = None
        n1, n2 = l1.unit_normal, l2.unit_normal
        sin = abs(float(n1[0] * n2[1] - n1[1] * n2[0]))
        if sin < CORNER_MIN_SIN:
            why = f"parallel to the first face (|sin| = {sin:.3f})"
        elif _x_overlap(p1[:, 0], p2[:, 0]) > CORNER_MAX_X_OVERLAP:
            why = "ghost: lies under the first face (x-spans overlap)"
        else:
            # Points above the candidate within its x-span, not on either face.
            lo, hi = _span(p2[:, 0])
            rest = remaining[~fit2.inliers]
            r = _rows(pts, rest)
            above = _rows(r, (r[:, 0] >= lo) & (r[:, 0] <= hi) & (l2.residuals(r) > thr))
            if above.shape[0] >= max(min_face, CORNER_TOP_FRACTION * p2.shape[0]):
                top = ransac(above, "line", threshold=thr, rng=gen, **kw)
                iters += top.iterations
                if top and top.n_inliers >= CORNER_TOP_FRACTION * p2.shape[0]:
                    xt = above[top.inliers, 0]
                    if (xt.max() - xt.min()) >= CORNER_TOP_COVER * (hi - lo):
                        why = "clutter: a surface lies above it across its x-span"
        if why is None:
            v = l1.intersect(l2)
            if not isinstance(v, np.ndarray):
                why = "parallel to the first face"
            else:
                g1 = _nearest(p1, v)
                g2 = _nearest(p2, v)
                a1, f1 = _ray_angle(l1, p1, v)
                a2, f2 = _ray_angle(l2, p2, v)
                if max(g1, g2) > max_gap:
                    why = f"faces meet {max(g1, g2):.2f} mm from the data (> {max_gap:.3g} mm)"
                elif min(f1, f2) < CORNER_RAY_FRACTION:
                    why = "a face extends across the vertex (not a corner)"
        if why is not None:
            rejected.append(why)
            remaining = np.setdiff1d(remaining, drop, assume_unique=True)
            continue
        in2 = np.zeros(n, bool)
        in2[drop] = True
        # A face is a ray: points near a line's extension beyond the vertex (clutter under the
        # other face, spikes) are not on that face.
        u1 = np.array([math.cos(a1), math.sin(a1)])
        u2 = np.array([math.cos(a2), math.sin(a2)])
        rx = pts[:, 0] - v[0]
        rz = pts[:, 1] - v[1]
        in1 = in1 & (rx * u1[0] + rz * u1[1] > -thr)
        in2 &= rx * u2[0] + rz * u2[1] > -thr
        p1, p2 = _rows(pts, in1), _rows(pts, in2)
        cov = _vertex_cov(l1, p1, l2, p2, v)
        corner = models.Corner.from_params(xc=float(v[0]), zc=float(v[1]), phi1=a1, phi2=a2)
        return CornerResult(model=corner, lines=(l1, l2), fits=(fit1, fit2), inliers1=in1,
                            inliers2=in2, corner=np.asarray(v, float), corner_cov=cov,
                            success=True, reason=None, threshold=thr, rejected=tuple(rejected),
                            iterations=iters)
    reason = "no second face" + (f" ({'; '.join(rejected)})" if rejected else "")
    return fail(reason, thr, (fit1,), in1, rejected, iters)


@dataclass(frozen=True, repr=False)
class HeadTailResult:
    """Outcome of :func:`fit_head_tail`: one contour holding two model types (paper 2.2, step 3).

    Attributes
    ----------
    head, tail : RansacResult
        Fits on the points left (x < split_x) and right of the split.
    split_x : float
        Where the contour changes model, mm.
    inliers : (N,) bool
        Inliers of either fit, in the input order.
    score : float
        head.score + tail.score.
    success : bool
    reason : str or None
    threshold : float
    """

    head: RansacResult
    tail: RansacResult
    split_x: float
    inliers: np.ndarray
    score: float
    success: bool
    reason: str | None
    threshold: float

    def __bool__(self):
        return bool(self.success)

    def __repr__(self):
        state = "ok" if self.success else f"failed: {self.reason}"
        return (f"HeadTailResult({state}, split_x={self.split_x:.4f}, head={self.head!r}, "
                f"tail={self.tail!r})")

    def to_dict(self):
        return {"head": self.head.to_dict(), "tail": self.tail.to_dict(),
                "split_x": float(self.split_x), "score": float(self.score),
                "success": bool(self.success), "reason": self.reason,
                "threshold": float(self.threshold)}


def fit_head_tail(points, model_head, model_tail, *, threshold=None, n_splits=15, min_fraction=0.1,
                  rng=None, **ransac_kw):
    """Fit a contour made of two models, head (small x) and tail (large x), and find the split.

    Candidate splits at ``n_splits`` x-quantiles between ``min_fraction`` and ``1 - min_fraction``
    are scored by the sum of the two MSAC costs; at the best one, each point is labelled by the
    model it is closer to and the split moves to the index that disagrees least with the labels;
    both models are then refitted on their sides (from the coarse models).

    Parameters
    ----------
    points : (N, 2) float array
    model_head, model_tail : str or CurveModel class
    threshold : float, optional
        None: a first guess from :func:`estimate_threshold`, then 3 robust sigmas of the inliers.
    n_splits : int
    min_fraction : float
        Each side keeps at least this fraction of the points.
    rng : numpy.random.Generator or int, optional
    **ransac_kw
        Passed to :func:`ransac` (probability, max_trials, ...).

    Returns
    -------
    HeadTailResult
    """
    pts = _check_points(points)
    if not np.isfinite(pts).all():
        raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    order = np.argsort(pts[:, 0], kind="stable")
    sp = pts[order]
    n = sp.shape[0]
    auto = threshold is None
    thr = estimate_threshold(sp) if auto else float(threshold)

    def fit_at(k, t, init_h=None, init_t=None):
        h = ransac(sp[:k], model_head, threshold=t, rng=gen, initial=init_h, **ransac_kw)
        tl = ransac(sp[k:], model_tail, threshold=t, rng=gen, initial=init_t, **ransac_kw)
        cost = (h.score if h else math.inf) + (tl.score if tl else math.inf)
        return h, tl, cost

    lo = int(math.ceil(min_fraction * n))
    ks = np.unique(np.linspace(lo, n - lo, int(n_splits)).round().astype(int))
    best = None
    for k in ks:
        if k < 2 or n - k < 2:
            continue
        h, tl, cost = fit_at(int(k), thr)
        if best is None or cost < best[3]:
            best = (int(k), h, tl, cost)
    if best is None or not math.isfinite(best[3]):
        h, tl = (best[1], best[2]) if best else (None, None)
        dummy = _failure(None, 0, 0, 0, thr, "too few points", "msac")
        h = h or dummy
        tl = tl or dummy
        return HeadTailResult(head=h, tail=tl, split_x=math.nan, inliers=np.zeros(len(pts), bool),
                              score=math.inf, success=False,
                              reason=f"no split gives two fits (head: {h.reason}; tail: {tl.reason})",
                              threshold=thr)
    k, h, tl, _ = best
    if auto:
        res = np.concatenate([h.model.residuals(sp[:k][h.inliers]),
                              tl.model.residuals(sp[k:][tl.inliers])])
        thr = max(THRESHOLD_SIGMAS * 1.4826 * float(np.median(np.abs(res - np.median(res)))),
                  THRESHOLD_FLOOR)
    # Move the split to where the points change from the head model to the tail model.
    rh = np.abs(h.model.residuals(sp))
    rt = np.abs(tl.model.residuals(sp))
    near = np.minimum(rh, rt) < thr
    head_lab = near & (rh < rt)
    tail_lab = near & (rt <= rh)
    # errors(k) = tail labels before k + head labels from k on.
    err = np.concatenate([[0], np.cumsum(tail_lab)]) + (head_lab.sum() - np.concatenate(
        [[0], np.cumsum(head_lab)]))
    lo_k, hi_k = max(lo, 2), min(n - lo, n - 2)
    k = int(lo_k + np.argmin(err[lo_k:hi_k + 1]))
    h, tl, cost = fit_at(k, thr, h.model, tl.model)
    split_x = 0.5 * (sp[k - 1, 0] + sp[k, 0])
    inl_sorted = np.concatenate([h.inliers, tl.inliers])
    inliers = np.zeros(n, bool)
    inliers[order] = inl_sorted
    ok = bool(h) and bool(tl)
    reason = None if ok else f"head: {h.reason}; tail: {tl.reason}"
    return HeadTailResult(head=h, tail=tl, split_x=float(split_x), inliers=inliers, score=cost,
                          success=ok, reason=reason, threshold=thr)


# --------------------------------------------------------------------------------------------
class Tracker:
    """Fit consecutive sections: the previous section's model is tried first.

    :meth:`fit` passes the last good model as ``initial`` to :func:`ransac`, which scores it first
    and draws its samples from that model's inliers, so a sweep of similar sections costs a few
    hypotheses each. If the warm fit keeps fewer than ``accept`` x the previous inlier ratio (the
    section changed), a cold start is run as well and the better score wins: tracking never
    returns a worse model than starting afresh would have on a changed section.

    Parameters
    ----------
    model : str or CurveModel class, optional
        Family to fit; None: taken from the first model passed to :meth:`update`.
    rng : numpy.random.Generator or int, optional
        Used by :meth:`fit` when it is called without an ``rng``.
    accept : float
        Warm result accepted when its inlier ratio >= accept * the previous one.
    **ransac_kw
        Passed to :func:`ransac`. Without a ``threshold``, the first cold fit's automatic
        threshold is kept for the following sections (the sensor's noise does not change).

    Attributes
    ----------
    model : CurveModel or None
        Last good model (what the next section starts from).
    n_warm, n_cold : int
        Sections fitted from the previous model / from scratch.
    """

    def __init__(self, model=None, *, rng=None, accept=0.8, **ransac_kw):
        self.family = _model_name(model) if model is not None else None
        self._rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.accept = float(accept)
        self.threshold = ransac_kw.pop("threshold", None)
        self.ransac_kw = ransac_kw
        self.model = None
        self.ratio = None
        self.n_warm = 0
        self.n_cold = 0

    def reset(self):
        """Forget the previous section (the next fit is a cold start)."""
        self.model = None
        self.ratio = None

    def update(self, fit):
        """Remember a successful fit's model (for callers that run :func:`ransac` themselves)."""
        if fit and getattr(fit, "model", None) is not None:
            self.model = fit.model
            self.family = self.family or getattr(fit.model, "name", None)
            inl = getattr(fit, "inliers", None)
            if inl is not None and len(inl):
                cnt = fit.n_inliers if isinstance(fit, RansacResult) else np.count_nonzero(inl)
                self.ratio = float(cnt) / len(inl)

    def fit(self, points, rng=None):
        """Fit one section; returns the :class:`RansacResult` (falsy on failure)."""
        if self.family is None:
            raise DataError(None, "Tracker needs a model family (Tracker('line') or update() first)")
        gen = self._rng if rng is None else rng
        kw = self.ransac_kw
        res = None
        if self.model is not None and getattr(self.model, "name", None) == self.family:
            res = ransac(points, self.family, threshold=self.threshold, rng=gen,
                         initial=self.model, **kw)
            if res and (self.ratio is None or res.inlier_ratio >= self.accept * self.ratio):
                self.n_warm += 1
                self.update(res)
                return res
        cold = ransac(points, self.family, threshold=self.threshold, rng=gen, **kw)
        self.n_cold += 1
        if res and (not cold or res.score <= cold.score):
            cold = res
        if cold:
            if self.threshold is None:
                self.threshold = cold.threshold
            self.update(cold)
        return cold


@dataclass(frozen=True, repr=False)
class TrackResult:
    """Outcome of :func:`track`: one fit per section of a sweep, as arrays.

    Attributes
    ----------
    family : str
        Model name.
    params : (S, P) float array
        Named parameters per section, columns :attr:`param_names` (NaN where the fit failed).
    param_names : tuple of str
    inliers : (S, M) bool
        Inliers per section (rows beyond the section's point count are False).
    counts : (S,) int
        Points per section.
    n_inliers, iterations, t_max, trials_degenerate, refits : (S,) int
    score : (S,) float
        MSAC cost (or outlier count) of each section's model.
    success : (S,) bool
    cold : (S,) bool
        Sections whose result came from a cold start (the first one, changed sections).
    reason : tuple of (str or None)
        Why a section failed.
    threshold : float
        Inlier distance used, mm.
    """

    family: str
    params: np.ndarray
    param_names: tuple
    inliers: np.ndarray
    counts: np.ndarray
    n_inliers: np.ndarray
    iterations: np.ndarray
    t_max: np.ndarray
    trials_degenerate: np.ndarray
    refits: np.ndarray
    score: np.ndarray
    success: np.ndarray
    cold: np.ndarray
    reason: tuple
    threshold: float
    _kernel: np.ndarray = field(default=None, repr=False)

    def __len__(self):
        return int(self.counts.shape[0])

    def __repr__(self):
        return (f"TrackResult({self.family}, sections={len(self)}, ok={int(self.success.sum())}, "
                f"cold={int(self.cold.sum())}, mean iterations={float(self.iterations.mean()):.2f}, "
                f"threshold={self.threshold:.4g})")

    def model(self, i, sections=None):
        """The fitted model of section ``i`` (None when it failed); ``sections`` (what was passed
        to :func:`track`) lets a circle whose arc the kernel could not tell compute it."""
        if not self.success[i]:
            return None
        family, deg = _KERNEL_FAMILIES[self.family]
        pts = None
        if sections is not None:
            pts = np.asarray(sections[i], dtype=float)[: int(self.counts[i])]
        w = self._kernel[i]
        if family == 2 and not w[7] > 0.0 and pts is None:
            return _build_model(self.family, family, deg, w)
        k = int(self.counts[i])
        return _fitted_model(self.family, family, deg, w, int(self.n_inliers[i]), pts,
                             self.inliers[i, :k])

    def result(self, i):
        """Section ``i`` as a :class:`RansacResult` (what :meth:`Tracker.fit` returns)."""
        k = int(self.counts[i])
        mask = self.inliers[i, :k].copy()
        fields = dict(iterations=int(self.iterations[i]), t_max=int(self.t_max[i]),
                      threshold=self.threshold, trials_degenerate=int(self.trials_degenerate[i]),
                      refits=int(self.refits[i]))
        if not self.success[i]:
            return RansacResult(model=None, inliers=mask, score=float(self.score[i]),
                                success=False, reason=self.reason[i],
                                n_inliers=int(self.n_inliers[i]), **fields)
        return RansacResult(model=self.model(i), inliers=mask, score=float(self.score[i]),
                            success=True, reason=None, n_inliers=int(self.n_inliers[i]), **fields)


def _stack_sections(points):
    """(S, M, 2) C-contiguous float64 array and (S,) counts from an array or a list of sections."""
    if isinstance(points, np.ndarray) and points.ndim == 3:
        if points.shape[2] != 2:
            raise DataError(None, f"sections must be an (S, M, 2) array of (x, z), got shape "
                                  f"{points.shape}")
        arr = np.ascontiguousarray(points, dtype=np.float64)
        return arr, np.full(arr.shape[0], arr.shape[1], dtype=np.int64)
    secs = [_check_points(p) for p in points]
    counts = np.array([p.shape[0] for p in secs], dtype=np.int64)
    arr = np.zeros((len(secs), int(counts.max()) if len(secs) else 0, 2))
    for i, p in enumerate(secs):
        arr[i, : p.shape[0]] = p
    return arr, counts


def track(sections, model, *, threshold=None, counts=None, probability=0.99, max_trials=10_000,
          scoring="msac", refine=True, rng=None, accept=0.8, min_inliers=None, seeds=None,
          initial=None, initial_ratio=None):
    """Fit a sweep of similar sections with tracking, in one compiled loop.

    The batch form of :class:`Tracker` for the compiled families (line, poly1-poly6, circle):
    each section starts from the previous section's model (scored first, sampling from its
    inliers), with the same acceptance rule and cold-start fallback, but without a Python call
    per section - the rate a scan of thousands of profiles needs.

    Parameters
    ----------
    sections : (S, M, 2) array or sequence of (N_i, 2) arrays
        Section points (x, z), mm, finite within each section's count.
    model : str
        "line", "poly1".."poly6" or "circle".
    threshold : float, optional
        Inlier distance, mm; None: the automatic threshold of :func:`ransac` on the first
        section, kept for the others.
    counts : (S,) int array, optional
        Points per section of an (S, M, 2) array (default: M each); rows beyond are ignored.
    probability, max_trials, scoring, refine, min_inliers :
        As for :func:`ransac`.
    rng : numpy.random.Generator or int, optional
        Seeds: one draw of (S, 2) 32-bit seeds (warm and cold fit of each section).
    accept : float
        A warm fit is kept when its inlier ratio >= accept x the previous one (:class:`Tracker`).
    seeds : (S,) or (S, 2) int array, optional
        The sampler's 32-bit seeds per section (warm, cold) instead of a draw from ``rng``; one
        column: the same seed for both, as :class:`Tracker` fits with an int ``rng`` (this is how
        :func:`deburr_lab.pipeline.process_scan` seeds its profiles).
    initial, initial_ratio : CurveModel and float, optional
        Continue a tracker: the first section starts from ``initial`` (a previous section's
        model) whose inlier ratio was ``initial_ratio`` (None: any warm fit is accepted), as
        :meth:`Tracker.fit` would after fitting that section.

    Returns
    -------
    TrackResult
    """
    name = _model_name(model)
    if name not in _KERNEL_FAMILIES:
        raise DataError(None, f"track() runs the compiled families {sorted(_KERNEL_FAMILIES)}, "
                              f"not {name!r} (use Tracker for the others)")
    if scoring not in ("msac", "ransac"):
        raise DataError(None, f"scoring must be 'msac' or 'ransac', got {scoring!r}")
    if not (0.0 < probability < 1.0):
        raise DataError(None, f"probability must lie in (0, 1), got {probability!r}")
    family, deg = _KERNEL_FAMILIES[name]
    P3, full = _stack_sections(sections)
    if counts is not None:
        counts = np.asarray(counts, dtype=np.int64).ravel()
        if counts.shape != full.shape or (counts < 0).any() or (counts > P3.shape[1]).any():
            raise DataError(None, f"counts must be {full.shape[0]} values in [0, {P3.shape[1]}]")
    else:
        counts = full
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    if threshold is None:
        first = next((i for i in range(len(counts)) if counts[i] > 0), None)
        fit = ransac(P3[first, : counts[first]], name, probability=probability,
                     max_trials=max_trials, scoring=scoring, refine=refine, rng=gen,
                     min_inliers=min_inliers) if first is not None else None
        threshold = fit.threshold if fit else THRESHOLD_FLOOR
    threshold = float(threshold)
    if not threshold > 0.0:
        raise DataError(None, f"threshold must be > 0 mm, got {threshold!r}")
    ns = 2 if family == 0 else (3 if family == 2 else deg + 1)
    need = _min_inliers(min_inliers, ns)
    K = _KERNELS or _kernels()
    n_sec = P3.shape[0]
    width = (deg + 2 if family == 1 else 3) + 4 + (3 if family == 2 else 0)
    kparams = np.full((n_sec, width), np.nan)
    cost = np.full(n_sec, np.inf)
    stats = np.zeros((n_sec, 7), dtype=np.int64)
    stats[:, 0] = K.FAILED
    mask = np.zeros(P3.shape[:2], dtype=bool)
    if seeds is None:
        seeds = gen.integers(0, 2**32, size=(n_sec, 2), dtype=np.int64)
    else:
        seeds = np.asarray(seeds, dtype=np.int64) % 2**32
        if seeds.ndim == 1:
            seeds = np.column_stack((seeds, seeds))
        if seeds.shape != (n_sec, 2):
            raise DataError(None, f"seeds must be ({n_sec},) or ({n_sec}, 2), got {seeds.shape}")
        seeds = np.ascontiguousarray(seeds)
    if initial is not None:
        if getattr(initial, "name", None) != name:
            raise DataError(None, f"initial model is a {getattr(initial, 'name', initial)!r}, "
                                  f"not a {name!r}")
        init0 = np.ascontiguousarray(_kernel_vector(family, deg, initial), dtype=np.float64)
        ratio0 = 0.0 if initial_ratio is None else float(initial_ratio)
    else:
        init0, ratio0 = _NO_INIT, 0.0
    K.run_track(family, P3, counts, deg, threshold, math.log1p(-probability), int(max_trials),
                scoring == "msac", bool(refine), seeds, family == 1, LO_STEPS, float(accept),
                need, kparams, cost, stats, mask, init0, initial is not None, ratio0)
    status = stats[:, 0]
    success = status == K.OK
    reason = tuple(None if s == K.OK else (
        "points contain NaN or inf" if s == K.NOT_FINITE else
        f"too few inliers ({stats[i, 3]} < {need})") for i, s in enumerate(status))
    names = _model_class(name).param_names
    params = np.full((n_sec, len(names)), np.nan)
    ok = success
    if family == 0:
        a, b, c = kparams[ok, 0], kparams[ok, 1], kparams[ok, 2]
        flip = (b < 0) | ((b == 0) & (a < 0))
        a, b, c = np.where(flip, -a, a), np.where(flip, -b, b), np.where(flip, -c, c)
        params[ok, 0] = np.arctan2(b, a)
        params[ok, 1] = c
    elif family == 2:
        params[ok] = kparams[ok, :3]
    else:
        params[ok, 0] = kparams[ok, deg + 1]
        params[ok, 1:] = kparams[ok, : deg + 1]
    return TrackResult(family=name, params=params, param_names=tuple(names), inliers=mask,
                       counts=counts, n_inliers=stats[:, 3].copy(), iterations=stats[:, 1].copy(),
                       t_max=stats[:, 2].copy(), trials_degenerate=stats[:, 4].copy(),
                       refits=stats[:, 5].copy(), score=cost, success=success,
                       cold=stats[:, 6].astype(bool), reason=reason, threshold=threshold,
                       _kernel=kparams)


# The two-line corner fit is the compiled one (deburr_lab.corner: the guards and results of
# _fit_corner_reference above, ~4x faster). (corner imports this module on first use only.)
from deburr_lab.corner import fit_corner  # noqa: E402
