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

Line, polynomial (degree 1-6) and circle run in compiled loops (:mod:`._ransac_kernels`,
numba, cached on disk); every other model of :mod:`deburr_lab.models` runs a batched numpy loop over
the model protocol (``from_sample``, ``residuals``, ``from_estimate``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab import models
from deburr_lab.errors import DataError
import deburr_lab.fit._ransac_kernels as K
from deburr_lab.fit.kernel import KERNEL_FAMILIES, NO_INIT, build_model, kernel_vector
from deburr_lab.fit.threshold import (
    FIRST_ROUND_TRIALS,
    MAX_THRESHOLD_ROUNDS,
    THRESHOLD_CAP,
    THRESHOLD_FLOOR,
    THRESHOLD_SETTLE,
    THRESHOLD_SIGMAS,
    noise_from_differences,
    threshold_from_fit,
)

__all__ = ['max_trials_for', 'RansacResult', 'ransac']


# Local-optimisation rounds per new best model (rarely more than two improve).
LO_STEPS = 3

# The numpy path (ellipse, superellipse) refits up to this many times while the cost drops: a
# superellipse hypothesis from six points covers part of the arc, and its inlier band widens
# refit by refit (3 refits left 3 of 40 seeded profiles > 5 um off the truth, 10 refits none).
LO_STEPS_NUMPY = 10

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
    noise : float
        Noise sigma, mm, from the residuals within a band of 2 thresholds around the model,
        corrected for the band's truncation (:func:`~deburr_lab.fit.threshold.band_sigma`): not
        shrunk by a threshold below the real scatter, unlike a MAD of the inliers. NaN when
        unknown (a failed fit; the numpy families at a given threshold).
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
    noise: float = math.nan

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
            "noise": None if not math.isfinite(self.noise) else float(self.noise),
        }

def model_class(model):

    if isinstance(model, str):
        return models.get_model(model)
    if isinstance(model, type):
        return model
    return type(model)

def model_name(model):
    if isinstance(model, str):
        return model
    return getattr(model, "name", None)

def check_points(points):
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 2:
        raise DataError(None, f"points must be an (N, 2) array of (x, z), got shape {pts.shape}")
    return pts

def rng_seed(rng):
    """Seed of the compiled sampler: an int seeds it directly (building a Generator costs
    ~10 us, as much as a tracked fit); a Generator gives one draw; None fresh entropy."""
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return int(rng) % 2**32, None
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    return int(gen.bit_generator.random_raw() & 0xFFFFFFFF), gen

def failure_result(cls, n, iterations, t_max, threshold, reason, scoring, degenerate=0, model=None,
             inliers=None, n_inliers=0, score=math.inf, refits=0):
    mask = np.zeros(n, bool) if inliers is None else inliers
    return RansacResult(model=model, inliers=mask, iterations=int(iterations), t_max=int(t_max),
                        score=float(score), success=False, reason=reason, threshold=float(threshold),
                        n_inliers=int(n_inliers), trials_degenerate=int(degenerate),
                        refits=int(refits), scoring=scoring)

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
        Inlier distance, mm (orthogonal). None: automatic - a first guess from the raw points
        (:func:`~deburr_lab.fit.threshold.estimate_threshold`: 3 sigmas from the 10 % quantile
        of second differences), then
        3 sigmas of the fit's residuals within a band of 2 thresholds around it, corrected for
        the band's truncation (:func:`~deburr_lab.fit.threshold.band_sigma`), and a refit, until
        it settles (:func:`auto_threshold_fit`). Never below :data:`THRESHOLD_FLOOR` (3 um).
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
    pts = check_points(points)
    if scoring not in ("msac", "ransac"):
        raise DataError(None, f"scoring must be 'msac' or 'ransac', got {scoring!r}")
    if not (0.0 < probability < 1.0):
        raise DataError(None, f"probability must lie in (0, 1), got {probability!r}")
    max_trials = int(max_trials)
    if max_trials < 1:
        raise DataError(None, f"max_trials must be >= 1, got {max_trials}")
    name = model_name(model)
    if threshold is None and name in KERNEL_FAMILIES:
        # (the automatic threshold in the compiled loop: _ransac_kernels._fit_auto)
        family, deg = KERNEL_FAMILIES[name]
        return ransac_kernel(pts, name, family, deg, None, probability, max_trials, scoring,
                             refine, rng, initial, sample, min_inliers)
    if threshold is None:
        if not np.isfinite(pts).all():
            raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
        kw = dict(probability=probability, max_trials=max_trials, scoring=scoring, refine=refine,
                  batch_size=batch_size, sample=sample, min_inliers=min_inliers)
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        return auto_threshold_fit(pts, model, gen, initial, kw)
    threshold = float(threshold)
    if not threshold > 0.0:
        raise DataError(None, f"threshold must be > 0 mm, got {threshold!r}")
    if name in KERNEL_FAMILIES:
        family, deg = KERNEL_FAMILIES[name]
        return ransac_kernel(pts, name, family, deg, threshold, probability, max_trials, scoring,
                              refine, rng, initial, sample, min_inliers)
    if not np.isfinite(pts).all():
        raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
    return _ransac_numpy(pts, model_class(model), threshold, probability, max_trials, scoring,
                         refine, rng, initial, batch_size, sample, min_inliers)

def auto_threshold_fit(pts, model, gen, initial, kw, first_guess=None):
    """:func:`ransac` with the automatic threshold: a first guess (``first_guess`` or
    :func:`estimate_threshold`) and a fit of at most FIRST_ROUND_TRIALS hypotheses, then rounds
    of :func:`threshold_from_fit` (three sigmas of the
    residuals within a band around the model, corrected for the band's truncation) and a refit
    from the model, while the threshold moves by more than THRESHOLD_SETTLE of itself.

    The noise estimate never comes from the inliers of the threshold it replaces: their MAD
    shrinks with that threshold (a first guess of half the noise gave ~0.4 noise sigmas and
    stayed there), the band's does not. It stays below THRESHOLD_CAP x 3 x the median-based
    noise of second differences (:func:`~deburr_lab.fit.threshold.noise_from_differences`), so
    a model that does not fit cannot widen its band to cover the misfit.
    """
    sigma_q, sigma_med = noise_from_differences(pts)
    t = (max(THRESHOLD_SIGMAS * sigma_q, THRESHOLD_FLOOR) if first_guess is None
         else float(first_guess))
    cap = max(THRESHOLD_CAP * THRESHOLD_SIGMAS * sigma_med, t)
    first = dict(kw, max_trials=min(kw["max_trials"], FIRST_ROUND_TRIALS))
    fit = ransac(pts, model, threshold=t, rng=gen, initial=initial, **first)
    for _ in range(MAX_THRESHOLD_ROUNDS):
        if not fit:
            return fit
        t1 = threshold_from_fit(fit.model, pts, fit.threshold, cap=cap)
        if abs(t1 - fit.threshold) <= THRESHOLD_SETTLE * fit.threshold:
            break
        again = ransac(pts, model, threshold=t1, rng=gen, initial=fit.model, **kw)
        if not again:
            break
        fit = again
    return fit

def min_inlier_count(min_inliers, ns):
    return max(2 * ns, 5) if min_inliers is None else int(min_inliers)

def fitted_model(name, family, deg, w, n_inl, pts, mask):
    """The model of a kernel result ``w`` with the extent its inliers cover (x range; a line's
    t range; a circle's arc) for evaluate()."""
    fitted = build_model(name, family, deg, w)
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

def ransac_kernel(pts, name, family, deg, threshold, probability, max_trials, scoring, refine, rng,
                   initial, sample, min_inliers):
    ns = 2 if family == 0 else (3 if family == 2 else deg + 1)
    n = pts.shape[0]
    if n < ns:
        return failure_result(None, n, 0, 0, THRESHOLD_FLOOR if threshold is None else threshold,
                        f"too few points ({n} < {ns} needed for a {name} sample)", scoring)
    spread = (family == 1) if sample is None else (sample == "spread")
    if initial is not None:
        if getattr(initial, "name", None) != name:
            raise DataError(None, f"initial model is a {getattr(initial, 'name', initial)!r}, "
                                  f"not a {name!r}")
        init = kernel_vector(family, deg, initial)
        has_init = True
    else:
        init = NO_INIT
        has_init = False
    seed, _ = rng_seed(rng)
    mask = np.empty(n, np.bool_)
    need = min_inlier_count(min_inliers, ns)
    opts = K.options(family, deg, threshold, math.log1p(-probability), max_trials,
                     scoring == "msac", refine, spread, LO_STEPS, seed, min_inl=need)
    status, w, iters, t_max, cost, n_inl, n_degen, n_refits, noise, threshold = K.fit_one(
        opts, np.ascontiguousarray(pts), init if has_init else NO_INIT, mask)
    if status == K.NOT_FINITE:
        raise DataError(None, "points contain NaN or inf (drop dropouts before fitting)")
    if not math.isfinite(cost) or (n_inl == 0 and n_degen >= iters):
        return failure_result(None, n, iters, t_max, threshold, "all samples degenerate", scoring, n_degen)
    fitted = fitted_model(name, family, deg, w, n_inl, pts, mask)
    if n_inl < need:
        return failure_result(None, n, iters, t_max, threshold,
                        f"too few inliers ({n_inl} < {need})", scoring, n_degen, model=fitted,
                        inliers=mask, n_inliers=n_inl, score=cost, refits=n_refits)
    return _ok_result(fitted, mask, iters, t_max, cost, threshold, n_inl, n_degen, n_refits,
                      scoring, noise)

def degeneracy_of(model, points):
    """``model.degeneracy(points)`` for models that have the test (closed curves: a sliver, a
    radius that dwarfs the points, a curve that does not span them), else None."""
    test = getattr(model, "degeneracy", None)
    return test(points) if test is not None else None


def _ok_result(model, mask, iters, t_max, cost, threshold, n_inl, n_degen, n_refits, scoring,
               noise=math.nan):
    """A successful :class:`RansacResult`, built without the frozen dataclass's per-field
    ``object.__setattr__`` (2 us, a tenth of a tracked fit): the same instance state."""
    res = object.__new__(RansacResult)
    res.__dict__.update(model=model, inliers=mask, iterations=iters, t_max=t_max, score=cost,
                        success=True, reason=None, threshold=threshold, n_inliers=n_inl,
                        trials_degenerate=n_degen, refits=n_refits, scoring=scoring, extra={},
                        noise=noise)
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
        return failure_result(None, n, 0, 0, threshold,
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
            if not cand or degeneracy_of(cand, pts):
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
            # (degenerate hypotheses - a sliver of an ellipse along a flat face, a curve that
            # does not span the profile - are skipped like degenerate samples)
            hyps.append(h if h and not degeneracy_of(h, pts) else None)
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
        return failure_result(None, n, iters, t_max, threshold, "all samples degenerate", scoring, n_degen)
    n_inl = int(np.count_nonzero(best_mask))
    need = min_inlier_count(min_inliers, ns)
    if n_inl < need:
        return failure_result(None, n, iters, t_max, threshold, f"too few inliers ({n_inl} < {need})",
                        scoring, n_degen, model=best, inliers=best_mask, n_inliers=n_inl,
                        score=best_cost, refits=n_refits)
    return RansacResult(model=best, inliers=best_mask, iterations=iters, t_max=int(t_max),
                        score=float(best_cost), success=True, reason=None, threshold=threshold,
                        n_inliers=n_inl, trials_degenerate=n_degen, refits=n_refits, scoring=scoring)
