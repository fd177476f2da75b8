"""2D matplotlib plots shared by the figures and notebooks.

Every function takes ``ax=None`` (a new figure and axes when None) and returns what it drew, so
callers can restyle or test it. Other stages append their functions below the model-selection
ones.
"""
import numpy as np

from deburr_lab.selection.select import format_cell
from deburr_lab.viz.style import COLORS, length_unit

__all__ = ["new_axes", "plot_profile", "plot_fit", "plot_residuals", "plot_selection_table",
           "robust_limits", "clip_to_view", "LIMIT_QUANTILES", "LIMIT_PAD"]

# Residual plots are scaled to the 0.5 / 99.5 % quantiles of what they show, padded by a quarter
# of that range: a few stray points (a reflection tens of mm off: issue 13's plot autoscaled to
# -37 mm) no longer flatten the band where the fit is judged; they are drawn at the edge, counted.
LIMIT_QUANTILES = (0.005, 0.995)
LIMIT_PAD = 0.25


def new_axes(ax=None, figsize=(6.0, 3.5)):
    """``ax`` itself, or the axes of a new figure."""
    if ax is not None:
        return ax
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=figsize)[1]


def plot_profile(points, ax=None, color=COLORS["points"], size=2.0, label="profile", **kw):
    """Scatter of profile points ``(N, 2)`` (x, z in mm) -> the ``PathCollection``."""
    ax = new_axes(ax)
    pts = np.asarray(points, dtype=float)
    out = ax.scatter(pts[:, 0], pts[:, 1], s=size, color=color, label=label, linewidths=0, **kw)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    return out


def plot_fit(model, ax=None, x_range=None, n=400, color=COLORS["fit"], label=None, **kw):
    """A curve model along ``x_range`` (default: the fitted extent) -> the ``Line2D``."""
    ax = new_axes(ax)
    curve = model.evaluate(x_range=x_range, n=n)
    (line,) = ax.plot(curve[:, 0], curve[:, 1], color=color, lw=1.0,
                      label=model.name if label is None else label, **kw)
    return line


def robust_limits(values, quantiles=LIMIT_QUANTILES, pad=LIMIT_PAD, include=()):
    """Axis limits ``(lo, hi)`` of ``values`` that a few strays do not stretch.

    Parameters
    ----------
    values : (N,) array
        What the axis shows (NaN ignored).
    quantiles : (2,) float
        Lower and upper quantile kept in view.
    pad : float
        Padding on each side, as a share of the quantile range.
    include : sequence of float
        Values the view must contain (0, +-epsilon, a noise band).

    Returns
    -------
    (float, float)

    Examples
    --------
    >>> r = np.r_[np.random.default_rng(0).normal(0.0, 0.01, 1000), -37.0, -36.5]
    >>> lo, hi = robust_limits(r, include=(0.0,))
    >>> -0.1 < lo < 0.0 < hi < 0.1
    True
    """
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    keep = [float(c) for c in include if np.isfinite(c)]
    if v.size:
        lo, hi = (float(q) for q in np.quantile(v, quantiles))
    else:
        lo, hi = (min(keep), max(keep)) if keep else (-1.0, 1.0)
    lo, hi = min([lo, *keep]), max([hi, *keep])
    span = hi - lo
    if not span > 0:
        span = max(abs(hi), 1e-3)
    return lo - pad * span, hi + pad * span


def clip_to_view(ax, x, y, lo, hi, color="0.3", **kw):
    """Set ``ax``'s y limits to ``(lo, hi)`` and draw the points of ``y`` beyond them as
    triangles at the edge they pass (pointing out of the view).

    Returns
    -------
    (int, int)
        Points below and above the view.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    ax.set_ylim(lo, hi)
    below = np.isfinite(y) & (y < lo)
    above = np.isfinite(y) & (y > hi)
    inset = 0.02 * (hi - lo)
    if below.any():
        ax.plot(x[below], np.full(int(below.sum()), lo + inset), "v", color=color, ms=3.5,
                mew=0, clip_on=False, **kw)
    if above.any():
        ax.plot(x[above], np.full(int(above.sum()), hi - inset), "^", color=color, ms=3.5,
                mew=0, clip_on=False, **kw)
    return int(below.sum()), int(above.sum())


def plot_residuals(points, model, ax=None, noise=None, scale=None, color=COLORS["fit"], band=True,
                   **kw):
    """Residual plot (the paper's Fig. 3): signed orthogonal residuals against x.

    Parameters
    ----------
    points : (N, 2) array
    model : CurveModel
    noise : float, optional
        Noise sigma, mm: draws the +/- 2 sigma band and the zero line.
    scale : float, optional
        Residual unit factor (1e3: micrometres, 1: mm); default µm unless the residuals reach
        1 mm (:func:`deburr_lab.viz.style.length_unit`).

    Returns
    -------
    dict
        ``{"points": PathCollection, "zero": Line2D, "band": PolyCollection or None,
        "residuals": (N,) array in mm, "unit": "µm" or "mm", "limits": (lo, hi) in the unit,
        "beyond": (n below, n above)}``: the view is :func:`robust_limits` (the 0.5 / 99.5 %
        quantiles padded, the noise band kept), the points beyond it drawn at its edges
        (:func:`clip_to_view`).
    """
    ax = new_axes(ax)
    pts = np.asarray(points, dtype=float)
    res = model.residuals(pts)
    if scale is None:
        # (the unit of what the view shows: strays beyond it do not turn µm into mm)
        top = float(np.quantile(np.abs(res), LIMIT_QUANTILES[1])) if res.size else 0.0
        unit, scale = length_unit(top)
    else:
        unit = {1e3: "µm", 1.0: "mm"}.get(scale, "")
    dots = ax.scatter(pts[:, 0], res * scale, s=1.0, color=color, linewidths=0, **kw)
    zero = ax.axhline(0.0, color="0.2", lw=0.6)
    fill = None
    if band and noise is not None:
        fill = ax.fill_between([pts[:, 0].min(), pts[:, 0].max()], -2 * noise * scale,
                               2 * noise * scale, color=COLORS["band"], zorder=0, lw=0,
                               label="± 2σ sensor noise")
    band_edge = () if noise is None else (-2 * noise * scale, 2 * noise * scale)
    lo, hi = robust_limits(res * scale, include=(0.0, *band_edge))
    below, above = clip_to_view(ax, pts[:, 0], res * scale, lo, hi)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel(f"residual ({unit})" if unit else "residual")
    return {"points": dots, "zero": zero, "band": fill, "residuals": res, "unit": unit,
            "limits": (lo, hi), "beyond": (below, above)}


def plot_selection_table(selection, ax=None, columns=("name", "n_params", "r2", "noise_ratio",
                                                      "durbin_watson", "structure_ratio",
                                                      "accepted"), fontsize=7):
    """The candidate table of a :class:`~deburr_lab.selection.Selection` as a matplotlib table.

    Returns the ``matplotlib.table.Table``; the accepted row is highlighted.
    """

    ax = new_axes(ax)
    ax.axis("off")
    rows = [[format_cell(r.get(c, ""), digits=3) for c in columns] for r in selection.table]
    table = ax.table(cellText=rows, colLabels=list(columns), loc="center", cellLoc="center")
    table.auto_set_font_size(False)
    table.set_fontsize(fontsize)
    for i, r in enumerate(selection.table, start=1):
        if r.get("accepted"):
            for j in range(len(columns)):
                table[i, j].set_facecolor("#d8f0d8")
    return table
