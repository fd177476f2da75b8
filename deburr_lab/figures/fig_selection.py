"""Fig. 3 of the paper: residual plots, (a, b) non-constant residuals, (c) an unsuitable model,
next to an accepted model with random residuals; on seeded synthetic profiles (the right model
is known) and on real SICK profiles (StripGroove's groove block, AnalyzeHeightMap's lying
cylinder).

Each column is one case: the profile with the fitted model on top, its residual plot below
(µm, grey band ± 2σ noise), and below that the statistics of
:func:`deburr_lab.selection.select_model` for that model (R², robust residual scale in noise
units, Durbin-Watson, runs, spread, structure), each next to the limit it is judged by.
"""
import math
from pathlib import Path

import numpy as np

from deburr_lab import selection
from deburr_lab.figures import figure, save_png
from deburr_lab.io.sick import load_sick
from deburr_lab.paths import figures_dir
from deburr_lab.selection.residuals import DW_BAND, RUNS_LIMIT, SPREAD_LIMIT, STRUCTURE_LIMIT
from deburr_lab.selection.select import NOISE_FACTOR
from deburr_lab.viz import plotting
from deburr_lab.viz.style import COLORS, figsize

__all__ = ["synthetic_cases", "real_cases", "residual_figure", "fig03_residuals",
           "fig03_residuals_real", "ARC_CANDIDATES", "REAL"]

X0, Z0 = 700.0, 50.0      # robot coordinates of the synthetic profiles, mm
NOISE = 0.005             # the LJ-X8080 preset of deburr_lab.synthetic, mm
ALPHA = 0.01              # significance level of select_model's residual tests (its default)


def _out(out):

    return figures_dir() if out is None else Path(out)


def synthetic_cases(seed=2022, n_points=1600):
    """The four synthetic cases of Fig. 3 -> list of dicts (label, points, model name, noise).

    (a) a line fitted to a slightly curved face (sagitta 40 um over 30 mm): a trend;
    (b) a line on a flat face whose noise grows 1 -> 4x along x (grazing incidence): a fan;
    (c) a line on a circular arc (r = 25 mm): U-shaped residuals, an unsuitable model;
    (d) the circle on the same arc: random residuals, accepted.
    """
    rng = np.random.default_rng(seed)
    x = np.linspace(X0 - 15.0, X0 + 15.0, n_points)
    u = x - X0
    curved = Z0 + 0.05 * u - 40e-3 * (u / 15.0) ** 2
    a = np.column_stack([x, curved + rng.normal(0, NOISE, x.size)])
    grow = np.linspace(0.6, 2.4, x.size)
    b = np.column_stack([x, Z0 - 0.1 * u + rng.normal(0, NOISE, x.size) * grow])
    r = 25.0
    xa = np.linspace(X0 - 12.0, X0 + 12.0, n_points)
    arc = Z0 - r + np.sqrt(r * r - (xa - X0) ** 2)
    c = np.column_stack([xa, arc + rng.normal(0, NOISE, xa.size)])
    return [
        dict(label="(a) line, slightly curved face", points=a, model="line", noise=None),
        dict(label="(b) line, noise growing in x", points=b, model="line", noise=None),
        dict(label="(c) line on an arc: unsuitable", points=c, model="line", noise=None),
        dict(label="(d) accepted: circle", points=c, model="circle", noise=None),
    ]


# Rows and x windows picked from the data (see notebooks/02-model-selection.py): StripGroove's
# block top (left of the groove) is bowed by ~0.3 mm over 26 mm; its groove bottom is flat.
# AnalyzeHeightMap rows 420-720 are the lying cylinder on a tilted plane; the arc spans x 1-22
# mm, its steep flanks (x < 4, x > 19) bend away from any smooth model (sensor artefacts), so
# the arc window is x 4-19 mm.
REAL = dict(groove_row=275, groove_top=(-22.0, 4.0), groove_bottom=(7.0, 12.5),
            cylinder_row=450, plane=(-36.0, -2.0), arc=(4.0, 19.0))

#: candidates for the real arc (no superellipse: the window shows only the top of the arc)
ARC_CANDIDATES = ("line", "poly2", "circle", "poly3", "poly4", "ellipse", "poly5", "poly6")


def real_cases(**params):
    """The four real cases of Fig. 3 (SICK height maps) -> list of dicts like
    :func:`synthetic_cases`; the last one is the model the selector accepts on the arc."""

    p = {**REAL, **params}
    groove = load_sick("StripGroove").profile(p["groove_row"]).points
    cyl = load_sick("AnalyzeHeightMap").profile(p["cylinder_row"]).points

    def window(points, lo_hi):
        lo, hi = lo_hi
        return points[(points[:, 0] > lo) & (points[:, 0] < hi)]

    top = window(groove, p["groove_top"])
    plane, arc = window(cyl, p["plane"]), window(cyl, p["arc"])
    chosen = selection.select_model(arc, candidates=ARC_CANDIDATES)
    return [
        dict(label=f"(a) line, StripGroove top (row {p['groove_row']})", points=top,
             model="line", noise=None),
        dict(label=f"(b) line, plane (row {p['cylinder_row']})",
             points=plane, model="line", noise=None),
        dict(label="(c) circle on the arc: unsuitable", points=arc, model="circle",
             noise=None),
        dict(label=f"(d) accepted: {chosen.name}", points=arc, model=chosen.name,
             noise=None),
    ]



def _verdict(points, model_name, noise):
    """select_model restricted to one candidate: its fitted model and its table row."""

    sel = selection.select_model(points, candidates=(model_name,), noise=noise)
    return sel.model, sel.table[0], sel


def criteria_rows(row, alpha=ALPHA):
    """The residual-plot statistics of one candidate next to the limits they are judged by.

    Returns a list of ``(name, value, limit, ok)``; the limits and rules are the selector's own
    (:mod:`deburr_lab.selection.residuals`; ``NOISE_FACTOR`` and ``r2_threshold = 0.99`` of
    :func:`deburr_lab.selection.select_model`): a statistic beyond its limit fails only when its
    test is also significant (p < ``alpha``); R² and the scale are alternatives (either passes).
    """
    r2 = row["r2"]
    lo, hi = DW_BAND
    runs_ok = not (row["runs_pvalue"] < alpha and row["runs_ratio"] < RUNS_LIMIT)
    spread_ok = not (row["levene_pvalue"] < alpha and row["spread_ratio"] > SPREAD_LIMIT)
    struct_ok = not (row["structure_pvalue"] < alpha and row["structure_ratio"] > STRUCTURE_LIMIT)
    return [
        ("R²", "–" if math.isnan(r2) else f"{r2:.4f}", "> 0.99",
         not math.isnan(r2) and r2 > 0.99),
        ("scale/σ", f"{row['noise_ratio']:.2f}", f"≤ {NOISE_FACTOR:g}",
         row["noise_ratio"] <= NOISE_FACTOR),
        ("DW", f"{row['durbin_watson']:.2f}", f"{lo:g}-{hi:g}", lo <= row["durbin_watson"] <= hi),
        ("runs ratio", f"{row['runs_ratio']:.2f}", f"≥ {RUNS_LIMIT:g}", runs_ok),
        ("spread", f"{row['spread_ratio']:.2f}", f"≤ {SPREAD_LIMIT:g}", spread_ok),
        ("structure/σ", f"{row['structure_ratio']:.2f}", f"≤ {STRUCTURE_LIMIT:g}", struct_ok),
    ]


def _criteria_table(ax, row):
    """Draw :func:`criteria_rows` as a small table in ``ax`` (axis off); the verdict on top."""
    ax.axis("off")
    verdict = "accepted" if row["accepted"] else "rejected"
    colour = COLORS["pass"] if row["accepted"] else COLORS["fail"]
    ax.text(0.0, 1.0, f"{row['name']} {verdict}", color=colour, fontweight="bold",
            transform=ax.transAxes, va="top", fontsize=7)
    ax.text(0.68, 1.0, "limit", transform=ax.transAxes, va="top", fontsize=6, color="0.4")
    for k, (name, value, limit, ok) in enumerate(criteria_rows(row)):
        y = 0.84 - 0.145 * k
        c = "0.1" if ok else COLORS["fail"]
        ax.text(0.0, y, name, transform=ax.transAxes, va="top", fontsize=6)
        ax.text(0.62, y, value, transform=ax.transAxes, va="top", ha="right", fontsize=6,
                color=c)
        ax.text(0.68, y, limit, transform=ax.transAxes, va="top", fontsize=6, color="0.4")
        ax.text(1.0, y, "✓" if ok else "✗", transform=ax.transAxes, va="top", ha="right",
                fontsize=6.5, color=COLORS["pass"] if ok else COLORS["fail"])


def residual_figure(cases, title=None):
    """Profile-and-fit over residual-plot columns, one per case, and the statistics against
    their limits below -> the matplotlib Figure."""
    import matplotlib.pyplot as plt


    fig, axes = plt.subplots(3, len(cases), figsize=figsize("double", 118.0),
                             gridspec_kw={"height_ratios": [1.0, 1.0, 0.62]})
    for k, case in enumerate(cases):
        pts = case["points"]
        model, row, sel = _verdict(pts, case["model"], case["noise"])
        top, bottom = axes[0, k], axes[1, k]
        plotting.plot_profile(pts, ax=top, size=0.8, label="profile")
        plotting.plot_fit(model, ax=top)
        top.set_title(case["label"], fontsize=7)
        top.legend(loc="best", markerscale=3)
        out = plotting.plot_residuals(pts, model, ax=bottom, noise=sel.noise,
                                      color=COLORS["points"])
        if k == 0:
            bottom.legend(handles=[out["band"]], loc="lower center", frameon=False)
        _criteria_table(axes[2, k], row)
    if title:
        fig.suptitle(title)
    return fig


@figure("fig03_residuals", paper="Fig. 3", notebook="02-model-selection.py",
        caption="Residual plots of candidate models (paper Fig. 3) on seeded synthetic profiles "
                "(5 µm noise, robot coordinates x ~ 700 mm): (a) a line on a slightly curved face "
                "(a trend), (b) a line on a face whose noise grows 4x along x (a fan: uneven "
                "spread), (c) a line on a circular arc (an unsuitable model), and (d) the circle "
                "on the same arc, which the selector accepts. Grey band: ± 2σ of the sensor noise "
                "estimated from the residuals. Below each plot, the statistics that turn the "
                "paper's four residual-plot criteria into tests, each next to the limit it is "
                "judged by (deburr_lab.selection): R², the robust residual scale in noise units, "
                "Durbin-Watson, the runs test's share of the expected sign changes, the spread "
                "ratio across the profile's thirds and the structure a degree-8 Legendre fit "
                "explains, in noise units. Either R² or the scale must pass; a statistic beyond "
                "its limit fails (red) only when its test is significant, p < 0.01.")
def fig03_residuals(out=None, seed=2022, n_points=1600):
    """Fig. 3 on seeded synthetic profiles (5 um noise, robot coordinates)."""
    fig = residual_figure(synthetic_cases(seed=seed, n_points=n_points))
    return [save_png(fig, _out(out) / "fig03_residuals.png")]


@figure("fig03_residuals_real", paper="Fig. 3", notebook="02-model-selection.py",
        caption="Residual plots on real SICK profiles: (a) a line on StripGroove's block top "
                "(bowed by ~0.3 mm: a trend), (b) a line on the tilted plane under the lying "
                "cylinder of AnalyzeHeightMap, (c) a circle on the cylinder's arc, unsuitable "
                "(the arc is not quite circular), and (d) the model the selector accepts on it. "
                "Grey band: ± 2σ noise; below, the statistics against their limits.")
def fig03_residuals_real(out=None, **params):
    """Fig. 3 on real SICK profiles (StripGroove, AnalyzeHeightMap)."""
    fig = residual_figure(real_cases(**params))
    return [save_png(fig, _out(out) / "fig03_residuals_real.png")]
