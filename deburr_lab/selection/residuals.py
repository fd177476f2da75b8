"""R^2 and the paper's residual-plot criteria as statistics (Fig. 3).

The paper (Sect. 2, step 4 and Fig. 3) accepts a boundary model when its coefficient of
determination ``R^2 = 1 - SS_res / SS_tot`` is high and its residual plot passes four criteria:
(1) residuals close to 0, (2) randomly and evenly spread in a band, (3) no consistent pattern,
(4) no predictable information. :func:`residual_tests` turns the four criteria into statistics
(t-test of the mean; spread ratio and Levene test across thirds plus the share of points beyond
4 sigma; Wald-Wolfowitz runs test, Durbin-Watson and Ljung-Box; an F-test of the residuals on a
Legendre basis of the position along the profile), and :func:`select_model` tries the candidates
from lowest order up (:data:`deburr_lab.models.ORDER`) and keeps the first that passes.

Two calibrations the paper does not need at its scale but 3,200-point profiles do:

* With thousands of points every p-value rejects tiny, harmless structure (sensor noise is not
  perfectly white). A test fails only when its p-value is below ``alpha`` AND its *effect size*
  is large: a mean beyond 0.25 noise, a spread ratio beyond 1.5, Durbin-Watson outside [1, 3]
  (lag-1 autocorrelation beyond 0.5), structure explained by the Legendre basis beyond 0.5 noise.
* R^2 of a flat face is near 0 even for the right line (SS_tot is then only noise), so the
  default rule also accepts a candidate whose robust residual scale is within ``noise_factor``
  times the sensor noise. ``rule="paper"`` keeps the paper's rule (R^2 > threshold AND tests).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.selection.noise import fast_median, robust_scale

__all__ = ['r_squared', 'adjusted_r_squared', 'information_criteria', 'runs_test', 'durbin_watson',
           'ljung_box', 'levene_median', 'residual_tests', 'ResidualTests']


# --- Limits of the residual tests (effect sizes; a test fails when p < alpha AND beyond these) ---
MEAN_LIMIT = 0.25          # |mean| / noise: a bias of a quarter of the noise is visible in a

                           # residual plot and shifts burr heights; below it a plot looks centred.
SPREAD_LIMIT = 2.0         # max / min robust scale over the profile's thirds (Levene's groups).

                           # A sensor's noise is along its viewing axis (z), so the orthogonal
                           # residuals of a correct model shrink by cos(slope) on steep parts:
                           # up to 1.55x on the synthetic LJ-X8080 profiles; a doubling is real.
OUTLIER_K = 4.0            # |residual| > 4 noise: probability 6e-5 for Gaussian noise ...

OUTLIER_LIMIT = 0.02       # ... so more than 2 % of such points is not noise ("bounded" band).

RUNS_LIMIT = 0.7           # runs / expected runs below 0.7: long same-sign runs (a pattern);

                           # white noise gives 1 +/- 0.035 at n = 3,200.
DW_BAND = (1.0, 3.0)       # Durbin-Watson ~ 2 (1 - r1): the band keeps |r1| < 0.5 (real sensors

                           # show r1 of 0.1-0.3 from their optics' smoothing).
ACF_LIMIT = 0.5            # max |autocorrelation| at lags 1..LJUNG_BOX_LAGS for Ljung-Box.

LJUNG_BOX_LAGS = 10

STRUCTURE_DEGREE = 8       # Legendre degree of the "predictable information" regression.

STRUCTURE_LIMIT = 0.5      # rms of the structure it explains / noise: half the noise is the least a

                           # (CAD) points fit the right model to ~1e-13 of it, a wrong one worse.
EXACT_RTOL = 1e-10         # residual rms below 1e-10 of the extent (3 pm at 30 mm) is an exact fit:

_THREADPOOL = []

def single_thread_blas():
    """Context limiting BLAS to one thread: the small tall least-squares problems of a selection
    run 2-50x slower multithreaded on a busy 2-core machine (thread hand-off dominates)."""
    import contextlib

    if not _THREADPOOL:
        try:
            from threadpoolctl import ThreadpoolController
            _THREADPOOL.append(ThreadpoolController())
        except ImportError:
            _THREADPOOL.append(None)
    ctl = _THREADPOOL[0]
    return contextlib.nullcontext() if ctl is None else ctl.limit(limits=1, user_api="blas")

def r_squared(residuals, observed):
    """The paper's coefficient of determination ``1 - SS_res / SS_tot``.

    Parameters
    ----------
    residuals : (N,) array
        ``e_i`` (the paper's ``y_i - f_i``; here the orthogonal distances, equal to the vertical
        ones to first order on the gentle slopes of a profile).
    observed : (N,) array
        ``y_i`` (the profile's z).

    Returns
    -------
    float
        NaN when ``SS_tot`` is 0 (a perfectly flat, noiseless profile) or for empty input.
    """
    e = np.asarray(residuals, dtype=np.float64)
    y = np.asarray(observed, dtype=np.float64)
    if e.shape != y.shape or e.ndim != 1:
        raise DataError(None, f"r_squared: residuals {e.shape} and observed {y.shape} must be (N,)")
    if e.size == 0:
        return math.nan
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    if ss_tot == 0.0:
        return math.nan
    return 1.0 - float(np.sum(e * e)) / ss_tot

def adjusted_r_squared(r2, n, n_params):
    """Adjusted R^2 ``1 - (1 - R^2) (n - 1) / (n - n_params)``.

    ``n_params`` counts every free parameter (the intercept too), so ``n - n_params`` is the
    residual degrees of freedom. NaN when ``n <= n_params``.
    """
    if n <= n_params or not math.isfinite(r2):
        return math.nan
    return 1.0 - (1.0 - r2) * (n - 1) / (n - n_params)

def information_criteria(residuals, n_params):
    """Gaussian AIC and BIC, ``n ln(SS/n) + 2k`` and ``n ln(SS/n) + k ln n`` -> ``(aic, bic)``."""
    e = np.asarray(residuals, dtype=np.float64)
    n = e.size
    ss = float(np.sum(e * e))
    if n == 0 or ss <= 0.0:
        return -math.inf, -math.inf
    base = n * math.log(ss / n)
    return base + 2.0 * n_params, base + n_params * math.log(n)

def positions_of(points):
    """Normalised position along the profile in [-1, 1] (cumulative chord length)."""
    step = np.hypot(*np.diff(points, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(step)])
    return 2.0 * s / s[-1] - 1.0 if s[-1] > 0 else np.linspace(-1.0, 1.0, s.size)

# --- Individual tests (small, reusable) ------------------------------------------------------
def runs_test(values):
    """Wald-Wolfowitz runs test of the signs of ``values`` about 0 -> ``(z, pvalue, ratio)``.

    ``ratio`` is the number of runs over its expectation ``2 n1 n2 / n + 1`` (1 for white noise,
    near 0 for a systematic pattern). Zeros are dropped. Two-sided normal p-value, no
    continuity correction: the same numbers as ``statsmodels.sandbox.stats.runs.runstest_1samp(
    values, cutoff=0, correction=False)``.
    """
    from scipy.special import ndtr

    v = np.asarray(values, dtype=np.float64)
    s = v[v != 0] > 0
    n1, n = int(s.sum()), s.size
    n2 = n - n1
    if n1 == 0 or n2 == 0:
        return math.nan, math.nan, math.nan
    runs = 1 + int(np.count_nonzero(s[1:] != s[:-1]))
    mu = 2.0 * n1 * n2 / n + 1.0
    var = 2.0 * n1 * n2 * (2.0 * n1 * n2 - n) / (n * n * (n - 1.0))
    if not var > 0:
        return math.nan, math.nan, runs / mu
    z = (runs - mu) / math.sqrt(var)
    return z, float(2.0 * ndtr(-abs(z))), runs / mu

def durbin_watson(values):
    """Durbin-Watson statistic ``sum (e_i - e_{i-1})^2 / sum e_i^2`` (2 for white noise)."""
    e = np.asarray(values, dtype=np.float64)
    ss = float(np.sum(e * e))
    return float(np.sum(np.diff(e) ** 2)) / ss if ss > 0 else math.nan

def ljung_box(values, lags=LJUNG_BOX_LAGS):
    """Ljung-Box portmanteau test -> ``(q, pvalue, acf)`` with ``acf`` at lags 1..``lags``.

    ``Q = n (n + 2) sum_k r_k^2 / (n - k)``, chi-square with ``lags`` degrees of freedom (as
    ``statsmodels.stats.diagnostic.acorr_ljungbox(values, lags=[lags])``).
    """
    from scipy.special import chdtrc

    e = np.asarray(values, dtype=np.float64)
    n = e.size
    lags = int(min(lags, n - 1))
    d = e - e.mean()
    denom = float(np.sum(d * d))
    if lags < 1 or denom == 0:
        return math.nan, math.nan, np.full(max(lags, 0), np.nan)
    acf = np.array([np.dot(d[k:], d[:-k]) / denom for k in range(1, lags + 1)])
    q = float(n * (n + 2) * np.sum(acf ** 2 / (n - np.arange(1, lags + 1))))
    return q, float(chdtrc(lags, q)), acf


def levene_median(groups):
    """Brown-Forsythe-Levene test (``scipy.stats.levene(*groups, center="median")``'s
    statistic and p-value, without its per-call overhead): the one-way ANOVA F of the absolute
    deviations from each group's median."""
    from scipy.special import fdtrc

    z = [np.abs(g - fast_median(g)) for g in groups]
    k = len(z)
    sizes = np.array([zi.size for zi in z], dtype=np.float64)
    total = float(sizes.sum())
    means = np.array([zi.mean() for zi in z])
    grand = float(np.sum(sizes * means)) / total
    between = float(np.sum(sizes * (means - grand) ** 2))
    within = float(sum(np.sum((zi - m) ** 2) for zi, m in zip(z, means)))
    if within <= 0.0:
        return (math.inf, 0.0) if between > 0 else (math.nan, math.nan)
    w = (total - k) / (k - 1) * between / within
    return w, float(fdtrc(k - 1, total - k, w))

# --- The paper's four residual-plot criteria ------------------------------------------------
@dataclass(frozen=True, repr=False)
class ResidualTests:
    """The paper's four residual-plot criteria as statistics (see :func:`residual_tests`).

    Attributes
    ----------
    n : int
    noise : float
        The noise sigma the effect sizes are measured against, mm.
    mean, mean_t, mean_pvalue : float
        (1) close to 0: mean residual (mm), its t statistic and two-sided p-value.
    spread_ratio, levene_pvalue, outlier_fraction : float
        (2) an even band: max/min robust scale over thirds, Brown-Forsythe-Levene p-value, share
        of |residual| > 4 noise.
    runs_z, runs_pvalue, runs_ratio, durbin_watson, r1, ljung_box_q, ljung_box_pvalue, max_acf :
        (3) no pattern: runs test, Durbin-Watson, lag-1 autocorrelation, Ljung-Box and the
        largest |autocorrelation| at lags 1..10.
    structure_f, structure_pvalue, structure_ratio : float
        (4) no predictable information: F-test of a degree-8 Legendre fit of the residuals
        along the profile, and the rms of what it explains over the noise.
    alpha : float
    passed : bool
    reasons : tuple of str
        One line per failed criterion (empty when passed).
    """

    n: int
    noise: float
    mean: float
    mean_t: float
    mean_pvalue: float
    spread_ratio: float
    levene_pvalue: float
    outlier_fraction: float
    runs_z: float
    runs_pvalue: float
    runs_ratio: float
    durbin_watson: float
    r1: float
    ljung_box_q: float
    ljung_box_pvalue: float
    max_acf: float
    structure_f: float
    structure_pvalue: float
    structure_ratio: float
    alpha: float
    passed: bool
    reasons: tuple = field(default=())

    STATISTICS = ("mean", "mean_pvalue", "spread_ratio", "levene_pvalue", "outlier_fraction",
                  "runs_ratio", "runs_pvalue", "durbin_watson", "r1", "ljung_box_pvalue",
                  "max_acf", "structure_ratio", "structure_pvalue")

    def to_dict(self):
        """JSON-able dict of every field."""
        out = {}
        for k, v in self.__dict__.items():
            if isinstance(v, tuple):
                out[k] = list(v)
            elif isinstance(v, (bool, np.bool_)):
                out[k] = bool(v)
            elif isinstance(v, (int, np.integer)):
                out[k] = int(v)
            else:
                out[k] = float(v)
        return out

    def __repr__(self):
        head = (f"ResidualTests(passed={self.passed}, n={self.n}, noise={self.noise:.3g}, "
                f"mean={self.mean:.3g}, spread_ratio={self.spread_ratio:.3g}, "
                f"runs_ratio={self.runs_ratio:.3g}, durbin_watson={self.durbin_watson:.3g}, "
                f"max_acf={self.max_acf:.3g}, structure_ratio={self.structure_ratio:.3g}")
        if self.reasons:
            head += f", reasons={list(self.reasons)}"
        return head + ")"

def residual_tests(residuals, positions=None, noise=None, alpha=0.01, exact=0.0):
    """Test residuals (in profile order) against the paper's four residual-plot criteria.

    Parameters
    ----------
    residuals : (N,) array
        Signed residuals in the order of the points along the profile (N >= 12).
    positions : (N,) array, optional
        Position of each point along the profile (x, or arc length); the structure test fits a
        Legendre basis over it. Default: the index.
    noise : float, optional
        Sensor noise sigma, mm. Default: estimated from the residuals' first differences
        (``1.4826 MAD(diff) / sqrt(2)``), which smooth structure does not inflate.
    alpha : float
        Significance level of every test.
    exact : float
        Residuals with an rms at or below this (mm) are round-off of an exact fit (noise-free
        CAD points): the statistics are still reported but nothing fails, since the scale-free
        ones (spread ratio, runs, autocorrelation) only describe floating-point noise there.

    Returns
    -------
    ResidualTests
        A test fails when its p-value is below ``alpha`` and its effect size exceeds the
        module's limit (``MEAN_LIMIT``, ``SPREAD_LIMIT``, ...); see the module docstring.
    """
    from scipy.special import fdtrc, stdtr

    e = np.asarray(residuals, dtype=np.float64)
    if e.ndim != 1 or e.size < 12:
        raise DataError(None, f"residual_tests: need (N,) residuals with N >= 12, got {e.shape}")
    if not np.all(np.isfinite(e)):
        raise DataError(None, "residual_tests: residuals hold NaN or inf")
    n = e.size
    if positions is None:
        pos = np.linspace(-1.0, 1.0, n)
    else:
        pos = np.asarray(positions, dtype=np.float64)
        if pos.shape != e.shape or not np.all(np.isfinite(pos)):
            raise DataError(None, "residual_tests: positions must be finite and shaped like "
                                  "residuals")
        span = pos.max() - pos.min()
        pos = 2.0 * (pos - pos.min()) / span - 1.0 if span > 0 else np.linspace(-1.0, 1.0, n)
    if noise is None:
        noise = robust_scale(np.diff(e)) / math.sqrt(2.0)
    noise = float(noise)
    if not noise > 0:
        noise = max(float(np.std(e)), 1e-12)   # quantised or noiseless data: any scale > 0
    reasons = []

    # (1) close to 0
    mean = float(e.mean())
    sd = float(e.std(ddof=1))
    mean_t = mean / (sd / math.sqrt(n)) if sd > 0 else 0.0
    mean_p = float(2.0 * stdtr(n - 1, -abs(mean_t)))
    if mean_p < alpha and abs(mean) > MEAN_LIMIT * noise:
        reasons.append(f"mean {mean:.3g} mm is {abs(mean) / noise:.2f} noise from 0 "
                       f"(p={mean_p:.2g})")

    # (2) even, bounded band
    thirds = np.array_split(e, 3)
    scales = np.array([robust_scale(t) for t in thirds])
    spread_ratio = float(scales.max() / scales.min()) if scales.min() > 0 else math.inf
    levene_p = levene_median(thirds)[1] if np.ptp(e) > 0 else 1.0
    if not math.isfinite(levene_p):
        levene_p = 1.0
    if levene_p < alpha and spread_ratio > SPREAD_LIMIT:
        reasons.append(f"uneven spread: robust scale changes {spread_ratio:.2f}x across the "
                       f"profile (Levene p={levene_p:.2g})")
    med = fast_median(e)
    outliers = float(np.count_nonzero(np.abs(e - med) > OUTLIER_K * noise)) / n
    if outliers > OUTLIER_LIMIT:
        reasons.append(f"unbounded: {100 * outliers:.1f} % of residuals beyond "
                       f"{OUTLIER_K:g} noise")

    # (3) no pattern
    runs_z, runs_p, runs_ratio = runs_test(e - med)
    if runs_p < alpha and runs_ratio < RUNS_LIMIT:
        reasons.append(f"runs: {runs_ratio:.2f} of the expected sign changes (p={runs_p:.2g})")
    dw = durbin_watson(e - mean)
    r1 = 1.0 - dw / 2.0 if math.isfinite(dw) else math.nan
    if math.isfinite(dw) and not DW_BAND[0] <= dw <= DW_BAND[1]:
        reasons.append(f"Durbin-Watson {dw:.2f} outside [{DW_BAND[0]:g}, {DW_BAND[1]:g}] "
                       f"(lag-1 autocorrelation {r1:.2f})")
    lb_q, lb_p, acf = ljung_box(e)
    max_acf = float(np.max(np.abs(acf))) if acf.size and np.all(np.isfinite(acf)) else math.nan
    if lb_p < alpha and max_acf > ACF_LIMIT:
        reasons.append(f"Ljung-Box: autocorrelation up to {max_acf:.2f} at lags "
                       f"1-{acf.size} (p={lb_p:.2g})")

    # (4) no predictable information
    deg = int(min(STRUCTURE_DEGREE, n // 4))
    basis = np.polynomial.legendre.legvander(pos, deg)
    # (normal equations: a Legendre basis on [-1, 1] of degree <= 8 is well conditioned, and a
    # 9 x 9 solve costs a tenth of lstsq's SVD on a few hundred rows)
    gram = basis.T @ basis
    try:
        coef = np.linalg.solve(gram, basis.T @ e)
    except np.linalg.LinAlgError:
        coef = np.linalg.lstsq(basis, e, rcond=None)[0]
    rss1 = float(np.sum((e - basis @ coef) ** 2))
    rss0 = float(np.sum((e - mean) ** 2))
    explained = max(rss0 - rss1, 0.0)
    dof = n - deg - 1
    if rss1 > 0:
        f_stat = (explained / deg) / (rss1 / dof)
        f_p = float(fdtrc(deg, dof, f_stat))
    else:
        f_stat, f_p = (math.inf, 0.0) if explained > 0 else (0.0, 1.0)
    structure_ratio = math.sqrt(explained / n) / noise
    if f_p < alpha and structure_ratio > STRUCTURE_LIMIT:
        reasons.append(f"predictable structure: a degree-{deg} fit along the profile explains "
                       f"{structure_ratio:.2f} noise rms (F-test p={f_p:.2g})")

    if reasons and float(np.sqrt(np.mean(e * e))) <= exact:
        reasons = []
    return ResidualTests(
        n=n, noise=noise, mean=mean, mean_t=float(mean_t), mean_pvalue=mean_p,
        spread_ratio=spread_ratio, levene_pvalue=levene_p, outlier_fraction=outliers,
        runs_z=float(runs_z), runs_pvalue=float(runs_p), runs_ratio=float(runs_ratio),
        durbin_watson=float(dw), r1=float(r1), ljung_box_q=float(lb_q),
        ljung_box_pvalue=float(lb_p), max_acf=max_acf, structure_f=float(f_stat),
        structure_pvalue=f_p, structure_ratio=float(structure_ratio), alpha=float(alpha),
        passed=not reasons, reasons=tuple(reasons))
