"""Tracking along a sweep of sections: each section starts from the previous model (warm start)
and falls back to a cold RANSAC when the section changed. :class:`Tracker` does it one section
at a time; :func:`track` fits a whole sweep in one compiled call with the same rules.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError
import deburr_lab.fit._ransac_kernels as K
from deburr_lab.fit.consensus import (
    LO_STEPS,
    RansacResult,
    check_points,
    fitted_model,
    min_inlier_count,
    model_class,
    model_name,
    ransac,
)
from deburr_lab.fit.kernel import KERNEL_FAMILIES, build_model, kernel_vector
from deburr_lab.fit.threshold import THRESHOLD_FLOOR

__all__ = ['Tracker', 'TrackResult', 'track']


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
        Passed to :func:`ransac`. Without a ``threshold``, every section gets its own automatic
        threshold, for its warm and its cold fit (the noise changes along a scan - matte and
        shiny areas of a casting - and a threshold carried from another section truncates the
        inliers and the noise estimate made from them).

    Attributes
    ----------
    model : CurveModel or None
        Last good model (what the next section starts from).
    n_warm, n_cold : int
        Sections fitted from the previous model / from scratch.
    """

    def __init__(self, model=None, *, rng=None, accept=0.8, **ransac_kw):
        self.family = model_name(model) if model is not None else None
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
        Inlier distance, mm: the one given, or (automatic, per section) the median over the
        sections that fitted.
    thresholds : (S,) float
        Inlier distance used per section, mm.
    noise : (S,) float
        Noise sigma per section, mm, from the residuals in a band of 2 thresholds around its
        model (:func:`~deburr_lab.fit.threshold.band_sigma`; NaN where the fit failed).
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
    thresholds: np.ndarray = None
    noise: np.ndarray = None

    def __len__(self):
        return int(self.counts.shape[0])

    @property
    def kernel(self):
        """``(S, W)`` the compiled kernel's parameter vectors per section (the absolute
        parameters, then the inliers' extent; NaN where the fit failed): what the models are
        built from, and what the engine's compiled residuals read."""
        return self._kernel

    def __repr__(self):
        return (f"TrackResult({self.family}, sections={len(self)}, ok={int(self.success.sum())}, "
                f"cold={int(self.cold.sum())}, mean iterations={float(self.iterations.mean()):.2f}, "
                f"threshold={self.threshold:.4g})")

    def model(self, i, sections=None):
        """The fitted model of section ``i`` (None when it failed); ``sections`` (what was passed
        to :func:`track`) lets a circle whose arc the kernel could not tell compute it."""
        if not self.success[i]:
            return None
        family, deg = KERNEL_FAMILIES[self.family]
        pts = None
        if sections is not None:
            pts = np.asarray(sections[i], dtype=float)[: int(self.counts[i])]
        w = self._kernel[i]
        if family == 2 and not w[7] > 0.0 and pts is None:
            return build_model(self.family, family, deg, w)
        k = int(self.counts[i])
        return fitted_model(self.family, family, deg, w, int(self.n_inliers[i]), pts,
                             self.inliers[i, :k])

    def result(self, i):
        """Section ``i`` as a :class:`RansacResult` (what :meth:`Tracker.fit` returns)."""
        k = int(self.counts[i])
        mask = self.inliers[i, :k].copy()
        thr = self.threshold if self.thresholds is None else float(self.thresholds[i])
        noise = math.nan if self.noise is None else float(self.noise[i])
        fields = dict(iterations=int(self.iterations[i]), t_max=int(self.t_max[i]),
                      threshold=thr, trials_degenerate=int(self.trials_degenerate[i]),
                      refits=int(self.refits[i]), noise=noise)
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
    secs = [check_points(p) for p in points]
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
    threshold : float or (S,) float array, optional
        Inlier distance, mm: one for all sections, or one per section (NaN entries: automatic);
        None: every section's own automatic threshold (:func:`ransac`'s rule, compiled: 3 noise
        sigmas from second differences, then from the residuals in a band around the model),
        for its warm and its cold fit - a threshold carried over from another section would
        truncate the inliers where the noise is larger.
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
        :func:`deburr_lab.engine.process_scan` seeds its profiles).
    initial, initial_ratio : CurveModel and float, optional
        Continue a tracker: the first section starts from ``initial`` (a previous section's
        model) whose inlier ratio was ``initial_ratio`` (None: any warm fit is accepted), as
        :meth:`Tracker.fit` would after fitting that section.

    Returns
    -------
    TrackResult

    Examples
    --------
    >>> x = np.linspace(0.0, 30.0, 600)
    >>> gen = np.random.default_rng(0)
    >>> secs = np.stack([np.column_stack((x, 0.01 * k + gen.normal(0, s, x.size)))
    ...                  for k, s in enumerate([0.002, 0.002, 0.008, 0.008])])
    >>> res = track(secs, "line", rng=1)
    >>> bool(res.success.all()), bool((res.thresholds[2:] > 2 * res.thresholds[:2]).all())
    (True, True)
    """
    name = model_name(model)
    if name not in KERNEL_FAMILIES:
        raise DataError(None, f"track() runs the compiled families {sorted(KERNEL_FAMILIES)}, "
                              f"not {name!r} (use Tracker for the others)")
    if scoring not in ("msac", "ransac"):
        raise DataError(None, f"scoring must be 'msac' or 'ransac', got {scoring!r}")
    if not (0.0 < probability < 1.0):
        raise DataError(None, f"probability must lie in (0, 1), got {probability!r}")
    family, deg = KERNEL_FAMILIES[name]
    P3, full = _stack_sections(sections)
    if counts is not None:
        counts = np.asarray(counts, dtype=np.int64).ravel()
        if counts.shape != full.shape or (counts < 0).any() or (counts > P3.shape[1]).any():
            raise DataError(None, f"counts must be {full.shape[0]} values in [0, {P3.shape[1]}]")
    else:
        counts = full
    n_sec = P3.shape[0]
    per_section = _section_thresholds(threshold, n_sec)
    seeds = _section_seeds(rng, seeds, n_sec)
    ns = 2 if family == 0 else (3 if family == 2 else deg + 1)
    need = min_inlier_count(min_inliers, ns)
    init0 = None
    if initial is not None:
        if getattr(initial, "name", None) != name:
            raise DataError(None, f"initial model is a {getattr(initial, 'name', initial)!r}, "
                                  f"not a {name!r}")
        init0 = kernel_vector(family, deg, initial)
    opts = K.options(family, deg, None, math.log1p(-probability), int(max_trials),
                     scoring == "msac", refine, family == 1, LO_STEPS, accept=float(accept),
                     min_inl=need, init=init0,
                     ratio0=0.0 if initial_ratio is None else float(initial_ratio))
    width = (deg + 2 if family == 1 else 3) + 4 + (3 if family == 2 else 0)
    kparams = np.full((n_sec, width), np.nan)
    fstats = np.empty((n_sec, K.F_SIZE))
    fstats[:, K.F_THRESHOLD] = per_section
    istats = np.zeros((n_sec, K.I_SIZE), dtype=np.int64)
    istats[:, K.I_STATUS] = K.FAILED
    mask = np.zeros(P3.shape[:2], dtype=bool)
    K.fit_sweep(opts, P3, counts, seeds, kparams, fstats, istats, mask)
    return _track_result(name, family, deg, kparams, fstats, istats, mask, counts, need,
                         threshold)


def _section_thresholds(threshold, n_sec):
    """(S,) thresholds from ``track``'s argument (NaN: automatic); DataError for bad ones."""
    if threshold is None:
        return np.full(n_sec, np.nan)
    t = np.asarray(threshold, dtype=np.float64)
    if t.ndim == 0:
        t = np.full(n_sec, float(t))
    if t.shape != (n_sec,):
        raise DataError(None, f"threshold must be one value or {n_sec} (one per section), got "
                              f"shape {t.shape}")
    if not np.all((t > 0.0) | np.isnan(t)):
        bad = t[~((t > 0.0) | np.isnan(t))][0]
        raise DataError(None, f"threshold must be > 0 mm, got {float(bad)!r}")
    return np.ascontiguousarray(t)


def _section_seeds(rng, seeds, n_sec):
    """(S, 2) int64 seeds (warm, cold) from ``seeds`` or one draw of ``rng``."""
    if seeds is None:
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        return gen.integers(0, 2**32, size=(n_sec, 2), dtype=np.int64)
    seeds = np.asarray(seeds, dtype=np.int64) % 2**32
    if seeds.ndim == 1:
        seeds = np.column_stack((seeds, seeds))
    if seeds.shape != (n_sec, 2):
        raise DataError(None, f"seeds must be ({n_sec},) or ({n_sec}, 2), got {seeds.shape}")
    return np.ascontiguousarray(seeds)


def _track_result(name, family, deg, kparams, fstats, istats, mask, counts, need, threshold):
    """The :class:`TrackResult` of a sweep's kernel outputs (named parameters per section)."""
    status = istats[:, K.I_STATUS]
    success = status == K.OK
    reason = tuple(None if s == K.OK else (
        "points contain NaN or inf" if s == K.NOT_FINITE else
        f"too few inliers ({istats[i, K.I_NINL]} < {need})") for i, s in enumerate(status))
    names = model_class(name).param_names
    n_sec = kparams.shape[0]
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
    used = fstats[:, K.F_THRESHOLD].copy()
    noise = np.where(success, fstats[:, K.F_NOISE], np.nan)
    if threshold is not None and np.ndim(threshold) == 0:
        summary = float(threshold)
    else:
        summary = float(np.median(used[success])) if success.any() else THRESHOLD_FLOOR
    return TrackResult(family=name, params=params, param_names=tuple(names), inliers=mask,
                       counts=counts, n_inliers=istats[:, K.I_NINL].copy(),
                       iterations=istats[:, K.I_ITERS].copy(),
                       t_max=istats[:, K.I_TMAX].copy(),
                       trials_degenerate=istats[:, K.I_NDEGEN].copy(),
                       refits=istats[:, K.I_NREFITS].copy(), score=fstats[:, K.F_COST].copy(),
                       success=success, cold=istats[:, K.I_COLD].astype(bool), reason=reason,
                       threshold=summary, _kernel=kparams, thresholds=used, noise=noise)
