"""Fig. 3 of the paper: residual plots, (a, b) non-constant residuals, (c) an unsuitable model,
next to an accepted model with random residuals; on seeded synthetic profiles (the right model
is known) and on real SICK profiles (StripGroove's groove block, AnalyzeHeightMap's lying
cylinder).

Each column is one case: the profile with the fitted model on top, its residual plot below
(um, grey band +/- 2 noise), titled with the verdict of :func:`deburr_lab.selection.select_model`
for that model (R^2, robust residual scale in noise units, Durbin-Watson, structure).
"""
import math
from pathlib import Path

import numpy as np

from deburr_lab import selection
from deburr_lab.figures import figure, save_png
from deburr_lab.io.sick import load_sick
from deburr_lab.paths import figures_dir
from deburr_lab.viz import plotting

__all__ = ["synthetic_cases", "real_cases", "residual_figure", "fig03_residuals",
           "fig03_residuals_real", "ARC_CANDIDATES", "REAL"]

X0, Z0 = 700.0, 50.0      # robot coordinates of the synthetic profiles, mm
NOISE = 0.005             # the LJ-X8080 preset of deburr_lab.synthetic, mm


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
        dict(label="(a) line on a slightly curved face", points=a, model="line", noise=None),
        dict(label="(b) line, noise growing along x", points=b, model="line", noise=None),
        dict(label="(c) line on an arc: unsuitable", points=c, model="line", noise=None),
        dict(label="accepted: circle on the arc", points=c, model="circle", noise=None),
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
        dict(label=f"(a) line on StripGroove's block top (row {p['groove_row']})", points=top,
             model="line", noise=None),
        dict(label=f"(b) line on the plane under the cylinder (row {p['cylinder_row']})",
             points=plane, model="line", noise=None),
        dict(label="(c) circle on the cylinder arc: unsuitable", points=arc, model="circle",
             noise=None),
        dict(label=f"accepted on the arc: {chosen.name}", points=arc, model=chosen.name,
             noise=None),
    ]



def _verdict(points, model_name, noise):
    """select_model restricted to one candidate: its fitted model and its table row."""

    sel = selection.select_model(points, candidates=(model_name,), noise=noise)
    return sel.model, sel.table[0], sel


def residual_figure(cases, title):
    """Profile-and-fit over residual-plot columns, one per case -> the matplotlib Figure."""
    import matplotlib.pyplot as plt


    fig, axes = plt.subplots(2, len(cases), figsize=(4.0 * len(cases), 6.2),
                             gridspec_kw={"height_ratios": [1.0, 1.1]})
    for k, case in enumerate(cases):
        pts = case["points"]
        model, row, sel = _verdict(pts, case["model"], case["noise"])
        top, bottom = axes[0, k], axes[1, k]
        plotting.plot_profile(pts, ax=top, size=1.5)
        plotting.plot_fit(model, ax=top)
        top.set_title(case["label"], fontsize=9)
        top.legend(fontsize=7, loc="best", markerscale=4)
        plotting.plot_residuals(pts, model, ax=bottom, noise=sel.noise)
        verdict = "accepted" if row["accepted"] else "rejected"
        r2 = "nan" if math.isnan(row["r2"]) else f"{row['r2']:.4f}"
        bottom.set_title(
            f"{model.name} {verdict}: R$^2$={r2}, scale={row['noise_ratio']:.2f} noise\n"
            f"DW={row['durbin_watson']:.2f}, runs={row['runs_ratio']:.2f}, "
            f"spread={row['spread_ratio']:.2f}, structure={row['structure_ratio']:.2f}",
            fontsize=8, color="#1a7f1a" if row["accepted"] else "#b01c1c")
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    return fig


@figure("fig03_residuals", paper="Fig. 3", notebook="02-model-selection.py")
def fig03_residuals(out=None, seed=2022, n_points=1600):
    """Fig. 3 on seeded synthetic profiles (5 um noise, robot coordinates)."""
    fig = residual_figure(synthetic_cases(seed=seed, n_points=n_points),
                          "Fig. 3 (synthetic, 5 um noise): residual plots of candidate models")
    return [save_png(fig, _out(out) / "fig03_residuals.png")]


@figure("fig03_residuals_real", paper="Fig. 3", notebook="02-model-selection.py")
def fig03_residuals_real(out=None, **params):
    """Fig. 3 on real SICK profiles (StripGroove, AnalyzeHeightMap)."""
    fig = residual_figure(real_cases(**params),
                          "Fig. 3 (real SICK profiles): residual plots of candidate models")
    return [save_png(fig, _out(out) / "fig03_residuals_real.png")]
