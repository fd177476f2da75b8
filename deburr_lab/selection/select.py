"""The lowest adequate order (paper Sec. 2.1 step 3): candidates from the lowest order up, the first
whose fit passes the rule wins; the table of every candidate's statistics.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deburr_lab import models as _models
from deburr_lab.errors import DataError
from deburr_lab.selection.noise import NOISE_FLOOR, estimate_noise, robust_scale
from deburr_lab.selection.residuals import (
    EXACT_RTOL,
    ResidualTests,
    adjusted_r_squared,
    information_criteria,
    positions_of,
    r_squared,
    residual_tests,
    single_thread_blas,
)

__all__ = ['select_model', 'Selection', 'format_table']


                           # residual plot reveals; a too-low order leaves 10-1000 x more.
NOISE_FACTOR = 1.5         # default rule: robust residual scale <= 1.5 noise is "at the noise"

# --- Selection ---------------------------------------------------------------------------------
TABLE_COLUMNS = ("name", "n_params", "r2", "adj_r2", "rms", "noise_ratio", "aic", "bic",
                 *ResidualTests.STATISTICS, "accepted", "reason")

@dataclass(frozen=True, repr=False)
class Selection:
    """Result of :func:`select_model`.

    Attributes
    ----------
    model : CurveModel or None
        The accepted model; when no candidate passes, the fitted candidate with the lowest BIC
        (``accepted`` is then False); None when no candidate could be fitted at all.
    name : str or None
    accepted : bool
    tests : ResidualTests or None
        The residual tests of ``model``.
    table : tuple of dict
        One row per candidate, columns :data:`TABLE_COLUMNS`: name, n_params, r2, adj_r2, rms
        (mm), noise_ratio (robust residual scale / noise), aic, bic, every residual statistic,
        accepted, reason ("" for the accepted one; why it was rejected or not tried otherwise).
    noise : float
        Noise sigma used (given or estimated), mm.
    rule : str
    r2_threshold : float
    """

    model: object
    name: str | None
    accepted: bool
    tests: ResidualTests | None
    table: tuple
    noise: float
    rule: str
    r2_threshold: float

    def to_dict(self):
        """JSON-able dict (model as ``{"name", "params"}``)."""
        return {"name": self.name, "accepted": bool(self.accepted),
                "model": None if self.model is None else self.model.to_dict(),
                "tests": None if self.tests is None else self.tests.to_dict(),
                "table": [dict(row) for row in self.table], "noise": float(self.noise),
                "rule": self.rule, "r2_threshold": float(self.r2_threshold)}

    def format_table(self, columns=("name", "n_params", "r2", "adj_r2", "rms", "noise_ratio",
                                    "bic", "runs_ratio", "durbin_watson", "structure_ratio",
                                    "accepted", "reason")):
        """The candidate table as fixed-width text."""
        return format_table(self.table, columns)

    def __repr__(self):
        status = "accepted" if self.accepted else "none accepted; lowest BIC"
        return (f"Selection(name={self.name!r} ({status}), noise={self.noise:.3g} mm, "
                f"rule={self.rule!r}, candidates={[r['name'] for r in self.table]})")

def format_cell(v, digits=4):
    """One table cell as text: booleans as yes/no, NaN as "-", floats in ``digits`` significant digits."""
    if isinstance(v, (bool, np.bool_)):
        return "yes" if v else "no"
    if isinstance(v, float):
        return "-" if math.isnan(v) else f"{v:.{digits}g}"
    return str(v)

def format_table(rows, columns=TABLE_COLUMNS):
    """Fixed-width text table of dict ``rows`` over ``columns`` (floats in 4 significant digits)."""
    cells = ([[str(c) for c in columns]]
             + [[format_cell(r.get(c, "")) for c in columns] for r in rows])
    widths = [max(len(row[i]) for row in cells) for i in range(len(columns))]
    lines = ["  ".join(v.ljust(w) for v, w in zip(row, widths)).rstrip() for row in cells]
    lines.insert(1, "  ".join("-" * w for w in widths))
    return "\n".join(lines)

def _empty_row(name, n_params, reason):
    row = dict.fromkeys(TABLE_COLUMNS, math.nan)
    row.update(name=name, n_params=n_params, accepted=False, reason=reason)
    return row

def select_model(points, candidates=None, r2_threshold=0.99, noise=None, rule="default",
                 alpha=0.01, noise_factor=NOISE_FACTOR, exhaustive=False, gates=None,
                 fitted=None, quick=False):
    """Choose the lowest-order adequate curve model for one segment of a profile.

    Parameters
    ----------
    points : (N, 2) array
        The segment's points in scan order (N >= 12).
    candidates : sequence of str or model classes, optional
        Tried in the given order (default :data:`deburr_lab.models.ORDER`, lowest order first;
        add ``"corner"`` where a corner is expected).
    r2_threshold : float
        The paper's R^2 threshold.
    noise : float, optional
        Sensor noise sigma, mm; estimated with :func:`estimate_noise` when None. Noise-free
        points (CAD sections) are judged against ``NOISE_FLOOR`` (1e-9) of their extent, and a
        fit to round-off (rms <= ``EXACT_RTOL`` of the extent) passes the residual tests.
    rule : {"default", "paper"}
        "paper": accept when R^2 > ``r2_threshold`` and the residual tests pass. "default":
        accept when (R^2 > ``r2_threshold`` or robust residual scale <= ``noise_factor * noise``)
        and the residual tests pass, so that a flat face (R^2 ~ 0 for the right line) works.
    alpha : float
        Significance level of the residual tests.
    noise_factor : float
        See ``rule``.
    exhaustive : bool
        Fit every candidate (full table); by default the candidates after the accepted one are
        listed as "not tried", which keeps the selection fast.
    gates : dict, optional
        ``{name: (other, ratio)}``: candidate ``name`` is fitted only when candidate ``other``
        was, with a residual scale within ``ratio`` noise (a superellipse after an ellipse that
        came close); otherwise it is listed as "not tried" (hopeless). Skips the slow fits that
        cannot win.
    fitted : dict, optional
        ``{name: model}``: models fitted already (a robust prefit's), used instead of
        ``from_estimate``.
    quick : bool
        Skip the residual tests of a candidate that fails the rule's R^2 / residual-scale part
        (it cannot be adequate; its table row lists no test statistics). The choice is the
        same; only the lowest-BIC fallback's tests are then computed afterwards.

    Returns
    -------
    Selection

    Notes
    -----
    "Lowest order" is the first adequate candidate in ``candidates``; the candidates right after
    it with the same parameter count (poly2 / circle, poly4 / ellipse in
    :data:`~deburr_lab.models.ORDER`) are fitted too and the adequate one with the lowest BIC is
    accepted, so an ellipse is not reported as a quartic merely because the quartic also fits.
    Residual statistics are computed in the order of ``points``, which must follow the profile.
    A candidate whose fit is degenerate (``degeneracy``: a sliver ellipse, a curve that does not
    span the points) is rejected.

    Examples
    --------
    >>> from deburr_lab.sim.synthetic import make_profile
    >>> sel = select_model(make_profile("circle", rng=3).points)
    >>> sel.name, sel.accepted
    ('circle', True)
    """
    with single_thread_blas():
        return _select(points, candidates, r2_threshold, noise, rule, alpha, noise_factor,
                       exhaustive, gates or {}, fitted or {}, quick)


class _Context:
    """What every candidate of one selection is judged with."""

    __slots__ = ("pts", "pos", "z", "n", "noise_eff", "extent", "alpha", "rule", "r2_threshold",
                 "noise_factor")


def _evaluate(ctx, cls, model, quick=False):
    """The table row of one fitted candidate and ``(model, tests, bic, adequate)``.

    ``quick``: a candidate that fails the rule's first part (R^2, or the residual scale at the
    noise) is rejected without the residual tests, which could not make it adequate (its row's
    test statistics are NaN; ``tests`` is None and computed later if it is the lowest-BIC
    fallback)."""
    pts = ctx.pts
    res = model.residuals(pts)
    r2 = r_squared(res, ctx.z)
    aic, bic = information_criteria(res, cls.n_params)
    ratio = robust_scale(res) / ctx.noise_eff
    r2_ok = math.isfinite(r2) and r2 > ctx.r2_threshold
    scale_ok = ctx.rule == "default" and ratio <= ctx.noise_factor
    why = []
    if not (r2_ok or scale_ok):
        r2_txt = "nan" if not math.isfinite(r2) else f"{r2:.4f}"
        msg = f"R^2 {r2_txt} <= {ctx.r2_threshold:g}"
        if ctx.rule == "default":
            msg += f" and residual scale {ratio:.2f} noise > {ctx.noise_factor:g}"
        why.append(msg)
    tests = None
    if not (quick and why):
        tests = residual_tests(res, positions=ctx.pos, noise=ctx.noise_eff, alpha=ctx.alpha,
                               exact=EXACT_RTOL * ctx.extent)
        why.extend(tests.reasons)
    row = {"name": cls.name, "n_params": cls.n_params, "r2": r2,
           "adj_r2": adjusted_r_squared(r2, ctx.n, cls.n_params),
           "rms": float(np.sqrt(np.mean(res * res))), "noise_ratio": float(ratio),
           "aic": aic, "bic": bic}
    row.update({k: (math.nan if tests is None else float(getattr(tests, k)))
                for k in ResidualTests.STATISTICS})
    row.update(accepted=False, reason="; ".join(why) + ("" if tests is not None else
                                                         " (residual tests not run)"))
    return row, (model, tests, bic, not why)


def _gate_reason(name, gates, rows):
    """Why a gated candidate is not tried (its reference's residual scale), or None."""
    if name not in gates:
        return None
    other, limit = gates[name]
    ref = next((r for r in rows if r["name"] == other), None)
    ratio = ref["noise_ratio"] if ref is not None else math.nan
    if ref is not None and math.isfinite(ratio) and ratio <= limit:
        return None
    what = "not fitted" if ref is None or not math.isfinite(ratio) else f"{ratio:.3g} noise"
    return f"not tried: hopeless ({other} left {what} > {limit:g})"


def _select(points, candidates, r2_threshold, noise, rule, alpha, noise_factor, exhaustive,
            gates, fitted, quick):
    pts = _models.as_points(points, min_rows=12)
    if rule not in ("default", "paper"):
        raise DataError(None, f"select_model: rule must be 'default' or 'paper', got {rule!r}")
    if not 0.0 < alpha < 1.0:
        raise DataError(None, f"select_model: alpha must lie in (0, 1), got {alpha}")
    names = _models.ORDER if candidates is None else tuple(candidates)
    if not names:
        raise DataError(None, "select_model: no candidates")
    classes = [_models.get_model(c) for c in names]
    if noise is None:
        noise = estimate_noise(pts)
    noise = float(noise)
    if not noise >= 0 or not math.isfinite(noise):
        raise DataError(None, f"select_model: noise must be a finite sigma >= 0, got {noise}")
    ctx = _Context()
    ctx.pts = pts
    # noise-free input (CAD sections): judge residuals against float64 round-off of the extent
    ctx.extent = float(np.ptp(pts, axis=0).max())
    ctx.noise_eff = max(noise, NOISE_FLOOR * ctx.extent, 1e-300)
    ctx.pos = positions_of(pts)
    ctx.z = pts[:, 1]
    ctx.n = pts.shape[0]
    ctx.alpha, ctx.rule, ctx.r2_threshold = alpha, rule, r2_threshold
    ctx.noise_factor = noise_factor
    rows, fits = [], {}
    first = None            # index of the first adequate candidate
    for i, cls in enumerate(classes):
        if first is not None and not exhaustive and any(
                classes[j].n_params != cls.n_params for j in range(first, i + 1)):
            # past the run of equal-order candidates that follows the first adequate one
            rows.append(_empty_row(cls.name, cls.n_params,
                                   f"not tried: {classes[first].name} is adequate"))
            continue
        gate = None if exhaustive else _gate_reason(cls.name, gates, rows)
        if gate:
            rows.append(_empty_row(cls.name, cls.n_params, gate))
            continue
        model = fitted.get(cls.name) or cls.from_estimate(pts)
        if not model:
            rows.append(_empty_row(cls.name, cls.n_params, f"fit failed: {model.message}"))
            continue
        degenerate = getattr(model, "degeneracy", None)
        why_degenerate = degenerate(pts) if degenerate is not None else None
        if why_degenerate:
            # (a sliver ellipse along a flat face fits as well as a line and calls points below
            # the face, past its ends, burrs: issue 13 req. 4)
            rows.append(_empty_row(cls.name, cls.n_params, f"degenerate: {why_degenerate}"))
            continue
        row, fits[i] = _evaluate(ctx, cls, model, quick)
        rows.append(row)
        if fits[i][3] and first is None:
            first = i
    model, tests, ok = _choose(classes, rows, fits, first)
    if model is not None and tests is None:
        tests = residual_tests(model.residuals(pts), positions=ctx.pos, noise=ctx.noise_eff,
                               alpha=alpha, exact=EXACT_RTOL * ctx.extent)
    return Selection(model=model, name=None if model is None else model.name, accepted=ok,
                     tests=tests, table=tuple(rows), noise=noise, rule=rule,
                     r2_threshold=float(r2_threshold))


def _choose(classes, rows, fits, first):
    """``(model, tests, accepted)``: the lowest adequate order - the first adequate candidate;
    at an equal parameter count (poly2 / circle, poly4 / ellipse) the adequate one with the
    lowest BIC - or, with none adequate, the fitted candidate with the lowest BIC. Marks the
    table's rows."""
    if first is None:
        if not fits:
            return None, None, False
        model, tests = min(fits.values(), key=lambda f: f[2])[:2]
        return model, tests, False
    group = [first]
    for j in range(first + 1, len(classes)):
        if classes[j].n_params != classes[first].n_params:
            break
        group.append(j)
    group = [j for j in group if j in fits and fits[j][3]]
    chosen = min(group, key=lambda j: fits[j][2])
    for j, (_, _, bic, adequate) in fits.items():
        if j == chosen:
            rows[j]["accepted"] = True
        elif adequate:
            rows[j]["reason"] = (f"adequate, but {classes[chosen].name} has a lower BIC"
                                 if classes[j].n_params == classes[chosen].n_params else
                                 f"adequate, but {classes[chosen].name} has a lower order")
    model, tests = fits[chosen][:2]
    return model, tests, True
