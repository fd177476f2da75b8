"""Figures of the robust fit (paper Figs. 4, 6 and 13), on synthetic and real SICK profiles.

- ``fig04_scans``: contour scans with the burr at the centre of the scan, (a) on a processed edge,
  (b) on a parting line / riser (synthetic, seeded), with the sensor's laser fan.
- ``fig06_ransac``: RANSAC fits of (a) the processed edge (:func:`deburr_lab.ransac.fit_corner`)
  and (b) the parting line (poly4), inliers, outliers and burr points marked.
- ``fig13_edge``: the two-line processed edge step by step: (a) contour, (b) first line,
  (c) second line on the points left, (d) the 6 mm cutter (radius 3 mm) at the corner.
- ``fig13_real``: the same machinery on real SICK profiles: groove walls (StripGroove, three
  sequential lines), the prism apex (AnalyzeHeightMap, :func:`fit_corner` and the cutter) and the
  lying cylinder (head/tail split: base-plate line + circle arc).

Every random draw is seeded; PNGs are byte-stable (:func:`deburr_lab.figures.save_png`).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from deburr_lab.burrs import detect_burrs
from deburr_lab.figures import figure, save_png
from deburr_lab.fit.consensus import ransac
from deburr_lab.fit.corner import fit_corner
from deburr_lab.fit.headtail import fit_head_tail
from deburr_lab.io.sick import load_sick
from deburr_lab.models import Line
from deburr_lab.paths import figures_dir
from deburr_lab.sim.synthetic import make_profile
from deburr_lab.viz.style import COLORS, figsize, format_length, format_measurement, scale_bar

__all__ = ["fig04_scans", "fig06_ransac", "fig13_edge", "fig13_real", "edge_profile",
           "parting_profile", "real_profiles", "cutter_circle"]

SEED = 2022
TOOL_RADIUS = 3.0  # mm: the 6 mm cutter of the paper
# Real rows, read off the bundled height maps (data/README.md): StripGroove row 275 crosses the
# groove (top faces, floor at ~62.7 mm; the walls themselves are in the laser's shadow);
# AnalyzeHeightMap row 40 crosses the triangular prism (apex at ~11 mm), row 400 the cylinder.
GROOVE = ("StripGroove", 275, (-6.0, 20.0))
PRISM = ("AnalyzeHeightMap", 40, (0.5, 21.0))  # the two faces (base plate left out)
CYLINDER = ("AnalyzeHeightMap", 400, (-40.0, 22.5))
# Thresholds for the real rows, mm, from their residual spread (the z step is 4.5 um, so second
# differences of flat parts are 0 and the automatic first guess collapses to the floor): the
# groove's top faces and floor scatter ~15 um, the prism's faces (0.2 mm pitch, 75 points) ~0.15 mm,
# the cylinder ~30 um.
REAL_THRESHOLD = {"groove": 0.05, "prism": 0.3, "cylinder": 0.1}
C_FACE1, C_FACE2, C_FACE3 = COLORS["fit"], COLORS["fit2"], COLORS["fit3"]
C_OUT, C_BURR, C_PTS = COLORS["outlier"], COLORS["burr"], COLORS["points"]

def _out(out):

    return Path(out) if out is not None else figures_dir()


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def edge_profile(outlier_fraction=0.3, rng=SEED):
    """Processed edge (convex corner, 45/30 deg faces) with a burr on the vertex, seeded."""

    params = {"xc": 0.0, "zc": 0.0, "phi1": math.radians(-160.0), "phi2": math.radians(-35.0)}
    return make_profile("corner", params=params, width=32.0, noise=0.005,
                        burrs=[{"x": 0.0, "height": 0.35, "width": 1.6, "shape": "triangle"}],
                        outlier_fraction=outlier_fraction or None, rng=rng)


def parting_profile(outlier_fraction=0.3, rng=SEED + 1):
    """Parting line / riser on a curved (poly4) surface: a flash burr at the centre, seeded."""

    params = {"x0": 0.0, "a0": 0.0, "a1": 0.02, "a2": -0.012, "a3": 0.0, "a4": 1.5e-5}
    return make_profile("poly4", params=params, width=32.0, noise=0.005,
                        burrs=[{"x": 0.0, "height": 0.4, "width": 1.2, "shape": "flash"}],
                        outlier_fraction=outlier_fraction or None, rng=rng)


def cutter_circle(corner_result, radius=TOOL_RADIUS, sensor=None):
    """Centre (2,) of the cutter circle at the corner, on the sensor side.

    Concave corner (the sensor looks into the sector between the rays): the circle tangent to
    both faces, centre on the bisector at ``radius / sin(alpha / 2)``. Convex corner (material
    inside the sector): the cutter rolls around the vertex, centre at ``radius`` along the outer
    bisector, touching the vertex (the edge being deburred).
    """
    m = corner_result.model
    v = np.array([m.xc, m.zc])
    u1 = np.array([math.cos(m.phi1), math.sin(m.phi1)])
    u2 = np.array([math.cos(m.phi2), math.sin(m.phi2)])
    bis = u1 + u2
    bis = bis / np.linalg.norm(bis)
    alpha = math.acos(float(np.clip(u1 @ u2, -1.0, 1.0)))
    sensor = np.array([v[0], v[1] + 100.0]) if sensor is None else np.asarray(sensor, float)
    concave = float((sensor - v) @ bis) > 0
    if concave:
        return v + bis * radius / math.sin(alpha / 2.0), True
    return v - bis * radius, False


def _burr_mask(model, prof, eps):
    """Burr and spike masks over ``prof.points`` (:func:`deburr_lab.burrs.detect_burrs`: chains of
    >= 4 points more than eps outside the fitted boundary on the sensor side are burrs)."""

    res = detect_burrs(prof.x, prof.z, prof.valid, model, eps=eps, sensor=prof.sensor)
    return res.mask[prof.valid], res.spikes[prof.valid]


def _sensor_of(prof):
    return np.asarray(prof.sensor, float)


def _mark_burr(ax, prof, **kw):
    truth = prof.burr[prof.valid]
    pts = prof.points
    return ax.plot(pts[truth, 0], pts[truth, 1], ".", ms=2.0, color=C_BURR, label="planted burr",
                   **kw)[0]


def _burr_inset(ax, prof, bounds, half_width=1.6):
    """A close-up of the planted burr in an inset (equal aspect, scale bar), linked to the panel."""
    pts = prof.points
    truth = prof.burr[prof.valid]
    xb = pts[truth, 0]
    xc = 0.5 * (xb.min() + xb.max())
    near = np.abs(pts[:, 0] - xc) < half_width
    z = pts[near, 1]
    ins = ax.inset_axes(bounds)
    ins.plot(pts[near & ~truth, 0], pts[near & ~truth, 1], ".", ms=1.2, color=C_PTS)
    ins.plot(pts[near & truth, 0], pts[near & truth, 1], ".", ms=1.6, color=C_BURR)
    ins.set_aspect("equal", adjustable="datalim")   # x and y limits follow from the data
    ins.set_xticks([])
    ins.set_yticks([])
    for side in ("top", "right"):
        ins.spines[side].set_visible(True)
    height = prof.burr_segments[0]["height_mm"] if prof.burr_segments else np.ptp(z)
    ins.set_title(f"burr, {format_length(height)} high", fontsize=6.5, pad=2)
    scale_bar(ins, 1.0, loc="upper left")
    ax.indicate_inset_zoom(ins, edgecolor="0.4", lw=0.6)
    return ins


@figure("fig04_scans", paper="Fig. 4", notebook="03-ransac-fitting.py",
        caption="Contour scans with the burr at the centre of the scan, as the paper's Fig. 4 "
                "asks: (a) a processed edge (convex corner, a 0.35 mm triangular burr on the "
                "vertex), (b) a parting line on a curved (poly4) surface with a 0.4 mm flash. "
                "Seeded synthetic LJ-X8080 profiles (3,200 points over 32 mm, 5 µm noise), drawn "
                "to scale. The laser fan (blue) opens from the sensor 73 mm above the part, "
                "beyond the top of the panel; insets: the burr close up (scale bar 1 mm).")
def fig04_scans(out=None):
    """Contour scans with the burr at the centre of the scan (processed edge, parting line)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=figsize("double", 68.0))
    handles = []
    for ax, prof, title in ((axes[0], edge_profile(0.0), "(a) processed edge"),
                            (axes[1], parting_profile(0.0), "(b) parting line / riser")):
        pts = prof.points
        sensor = _sensor_of(prof)
        lo, hi = prof.x_range
        zmin = float(np.nanmin(pts[:, 1]))
        top = zmin + 19.0          # both panels show 19 mm of height: the same scale
        # The laser fan is drawn to scale: from the sensor (far above the panel) to the ends of
        # the profile; it leaves the panel through the top edge.
        for xe in (lo, hi):
            z_end = pts[np.argmin(np.abs(pts[:, 0] - xe)), 1]
            fan = ax.plot([sensor[0], xe], [sensor[1], z_end], color=COLORS["laser"], lw=0.8,
                          label=f"laser fan, from the sensor at z = {sensor[1]:.0f} mm")[0]
        ax.annotate(f"to the sensor\n(z = {sensor[1]:.0f} mm)", xy=(sensor[0], top),
                    xytext=(0, -14), textcoords="offset points", ha="center", va="top",
                    fontsize=6.5, color=COLORS["laser"],
                    arrowprops=dict(arrowstyle="->", color=COLORS["laser"], lw=0.7))
        prof_line = ax.plot(pts[:, 0], pts[:, 1], ".", ms=0.8, color=C_PTS,
                            label=f"profile ({len(pts):,} points)")[0]
        burr = _mark_burr(ax, prof)
        centre = ax.axvline(0.5 * (lo + hi), color="0.5", lw=0.5, ls=":",
                            label="scan centre")
        _burr_inset(ax, prof, [0.62, 0.52, 0.35, 0.3] if ax is axes[0] else [0.62, 0.3, 0.35, 0.3])
        ax.set_title(title)
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_xlim(lo - 1.0, hi + 1.0)
        ax.set_ylim(zmin - 1.0, top)
        ax.set_aspect("equal", adjustable="box")
        handles = [prof_line, burr, fan, centre]
    fig.legend(handles=handles, loc="outside lower center", ncol=4, frameon=False)
    return [save_png(fig, _out(out) / "fig04_scans.png")]


def _curve(model):
    """Points along a fitted model over the extent of its inliers."""
    if getattr(model, "name", "") != "line" and getattr(model, "x_range", None) is not None:
        return model.evaluate(x_range=model.x_range)
    return model.evaluate()


def _panel_fit(ax, pts, inl_sets, models, colors, labels, burr, title):
    used = np.zeros(pts.shape[0], bool)
    for inl in inl_sets:
        used |= inl
    ax.plot(pts[~used, 0], pts[~used, 1], ".", ms=1.2, color=C_OUT, label="outliers")
    for inl, model, col, lab in zip(inl_sets, models, colors, labels):
        ax.plot(pts[inl, 0], pts[inl, 1], ".", ms=1.0, color=col, alpha=0.5)
        curve = _curve(model)
        ax.plot(curve[:, 0], curve[:, 1], "-", color=col, lw=1.0, label=lab)
    if burr is not None:
        burr, spikes = burr
        ax.plot(pts[burr, 0], pts[burr, 1], ".", ms=2.0, color=C_BURR, label="burr (f > ε)")
        ax.plot(pts[spikes, 0], pts[spikes, 1], "x", ms=2.5, mew=0.6, color=COLORS["spike"],
                label="spikes (1-3 points)")
    ax.set_title(title)
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")


@figure("fig06_ransac", paper="Fig. 6", notebook="03-ransac-fitting.py",
        caption="RANSAC fits with 30 % planted outliers (multipath clutter below the surface, "
                "spikes above it): (a) a processed edge fitted by fit_corner (a RANSAC line, then "
                "a second line on the points left), (b) a parting line fitted by ransac(poly4) "
                "(MSAC scoring with local optimisation). Burr points are the chains of at least 4 "
                "points more than ε outside the fit on the sensor side; the titles give the "
                "automatic inlier threshold and the iterations against the adaptive bound t_max.")
def fig06_ransac(out=None, outlier_fraction=0.3):
    """RANSAC fits of a processed edge (two lines) and a parting line (poly4), burrs marked."""

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=figsize("double", 70.0))
    edge = edge_profile(outlier_fraction)
    pts = edge.points
    res = fit_corner(pts, rng=SEED)
    eps = res.threshold + 3.0 * edge.noise
    burr = _burr_mask(res.model, edge, eps)
    f1, f2 = res.fits
    _panel_fit(axes[0], pts, [res.inliers1, res.inliers2], res.lines, [C_FACE1, C_FACE2],
               ["face 1 (RANSAC line)", "face 2 (line on the rest)"], burr,
               f"(a) processed edge, fit_corner: threshold {format_length(res.threshold)},\n"
               f"{f1.iterations} + {f2.iterations} iterations (t_max {f1.t_max} + {f2.t_max})")
    part = parting_profile(outlier_fraction)
    pts = part.points
    fit = ransac(pts, "poly4", rng=SEED)
    eps = fit.threshold + 3.0 * part.noise
    burr = _burr_mask(fit.model, part, eps)
    _panel_fit(axes[1], pts, [fit.inliers], [fit.model], [C_FACE1], ["poly4 (MSAC + LO)"], burr,
               f"(b) parting line, ransac(poly4): threshold {format_length(fit.threshold)},\n"
               f"{fit.iterations} iterations (t_max {fit.t_max}), "
               f"{fit.n_inliers:,} of {len(pts):,} points inliers")
    handles, labels = axes[0].get_legend_handles_labels()
    h1, l1 = axes[1].get_legend_handles_labels()
    handles.insert(3, h1[1])
    labels.insert(3, l1[1])
    fig.legend(handles, labels, loc="outside lower center", ncol=6, frameon=False,
               markerscale=2)
    return [save_png(fig, _out(out) / "fig06_ransac.png")]


def _draw_cutter(ax, res, sensor=None, radius=TOOL_RADIUS):
    centre, concave = cutter_circle(res, radius, sensor)
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), color=COLORS["cutter"],
            lw=1.0, label=f"cutter, r = {radius:g} mm")
    ax.plot(*centre, "+", color=COLORS["cutter"], ms=5)
    return centre, concave


@figure("fig13_edge", paper="Fig. 13", notebook="03-ransac-fitting.py",
        caption="The two-line processed edge of the paper's Fig. 13, step by step, on a seeded "
                "synthetic profile with 30 % outliers: (a) the contour information, (b) the first "
                "RANSAC line and its inliers, (c) the second line fitted on the points the first "
                "left, (d) the corner (intersection of the two lines, with its standard deviation "
                "from the line covariances) and the 6 mm cutter rolling round the convex vertex.")
def fig13_edge(out=None, outlier_fraction=0.3):
    """Two-line processed edge: (a) contour, (b) first line, (c) second line, (d) cutter."""

    plt = _plt()
    prof = edge_profile(outlier_fraction, rng=SEED + 13)
    pts = prof.points
    res = fit_corner(pts, rng=SEED)
    l1, l2 = res.lines
    fig, axes = plt.subplots(2, 2, figsize=figsize("double", 112.0), sharex=True, sharey=True)
    ax = axes[0, 0]
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.0, color=C_PTS, label="profile points")
    ax.set_title("(a) contour information")
    ax = axes[0, 1]
    ax.plot(pts[~res.inliers1, 0], pts[~res.inliers1, 1], ".", ms=1.0, color=C_OUT,
            label="not on the line")
    ax.plot(pts[res.inliers1, 0], pts[res.inliers1, 1], ".", ms=1.0, color=C_FACE1)
    c = l1.evaluate()
    ax.plot(c[:, 0], c[:, 1], color=C_FACE1, lw=1.0, label="first line")
    ax.set_title(f"(b) first line: {res.inliers1.sum():,} inliers")
    ax = axes[1, 0]
    rest = ~res.inliers1
    ax.plot(pts[rest & ~res.inliers2, 0], pts[rest & ~res.inliers2, 1], ".", ms=1.0, color=C_OUT)
    ax.plot(pts[res.inliers2, 0], pts[res.inliers2, 1], ".", ms=1.0, color=C_FACE2)
    c = l2.evaluate()
    ax.plot(c[:, 0], c[:, 1], color=C_FACE2, lw=1.0, label="second line")
    ax.set_title(f"(c) second line on the {rest.sum():,} points left: "
                 f"{res.inliers2.sum():,} inliers")
    ax = axes[1, 1]
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=0.8, color=C_PTS)
    v = res.corner
    for line, col in ((l1, C_FACE1), (l2, C_FACE2)):
        c = line.evaluate()
        ax.plot(c[:, 0], c[:, 1], color=col, lw=1.0)
    _draw_cutter(ax, res, _sensor_of(prof))
    sx, sz = res.corner_sigma
    ax.plot(*v, "o", mfc="none", color="k", ms=4, mew=0.7, label="corner")
    ax.annotate(f"corner x = {format_measurement(v[0], sx, 'µm')}\n"
                f"z = {format_measurement(v[1], sz, 'µm')}", v, xytext=(-60, -70),
                textcoords="offset points", fontsize=6.5, ha="center",
                arrowprops=dict(arrowstyle="->", lw=0.6, color="k"))
    ax.set_title("(d) corner and cutter (6 mm end mill)")
    for a in axes.ravel():
        a.set_aspect("equal", adjustable="box")
    for a in axes[1]:
        a.set_xlabel("x (mm)")
    for a in axes[:, 0]:
        a.set_ylabel("z (mm)")
    handles = []
    for a in axes.ravel():
        handles += a.get_legend_handles_labels()[0]
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), frameon=False,
               markerscale=3)
    return [save_png(fig, _out(out) / "fig13_edge.png")]


def real_profiles():
    """The real SICK rows of :func:`fig13_real`: ``{"groove", "prism", "cylinder"}`` -> (N, 2)."""

    out = {}
    for key, (name, row, xr) in (("groove", GROOVE), ("prism", PRISM), ("cylinder", CYLINDER)):
        p = load_sick(name).profile(row).points
        out[key] = p[(p[:, 0] >= xr[0]) & (p[:, 0] <= xr[1])]
    return out


def fit_groove(points, threshold=REAL_THRESHOLD["groove"], n_lines=3, rng=SEED):
    """Sequential lines on a groove profile: fit, remove the inliers, fit again (n_lines times).

    Each line keeps only its largest x-contiguous run of inliers (a line also passes through the
    other top face at the same height: one face per line, split at gaps > 1 mm).
    """

    gen = np.random.default_rng(rng)
    left = np.ones(points.shape[0], bool)
    fits = []
    for _ in range(n_lines):
        idx = np.flatnonzero(left)
        fit = ransac(points[idx], "line", threshold=threshold, rng=gen)
        if not fit:
            break
        inl = idx[fit.inliers]
        x = points[inl, 0]
        order = np.argsort(x)
        breaks = np.flatnonzero(np.diff(x[order]) > 1.0)
        runs = np.split(order, breaks + 1)
        keep = inl[max(runs, key=len)]
        mask = np.zeros(points.shape[0], bool)
        mask[keep] = True

        model = Line.from_estimate(points[mask])
        fits.append((model, mask))
        left &= ~mask
    return fits


@figure("fig13_real", paper="Figs. 6 and 13 (real SICK profiles)", notebook="03-ransac-fitting.py",
        caption="The same fits on real SICK height-map rows (data/README.md): (a) StripGroove row "
                "275 across the groove, three sequential RANSAC lines (left top face, floor, right "
                "top face); the groove walls lie in the laser's shadow, so the floor's ends mark "
                "them; the rounded edges are what no line explains. (b) AnalyzeHeightMap row 40 "
                "across the triangular prism: fit_corner gives the apex and the 6 mm cutter "
                "touches it. (c) Row 400 across the lying cylinder: a head/tail split into the "
                "base-plate line and a circle arc.")
def fig13_real(out=None):
    """Real SICK profiles: groove walls (sequential lines), prism apex (corner + cutter),
    lying cylinder (head/tail split: line + circle)."""

    plt = _plt()
    prof = real_profiles()
    fig, axes = plt.subplots(1, 3, figsize=figsize("double", 66.0))
    ax = axes[0]
    pts = prof["groove"]
    fits = fit_groove(pts)
    used = np.zeros(pts.shape[0], bool)
    floor = min(fits, key=lambda f: f[0].evaluate()[:, 1].mean())
    floor_x = float(pts[floor[1], 0].mean())
    for (model, mask), col in zip(fits, (C_FACE1, C_FACE2, C_FACE3)):
        used |= mask
        xs = pts[mask, 0]
        side = "left" if xs.mean() < floor_x else "right"
        name = "floor" if model is floor[0] else f"{side} top face"
        ax.plot(pts[mask, 0], pts[mask, 1], ".", ms=1.0, color=col)
        c = model.evaluate(x_range=(xs.min(), xs.max()), n=2)
        ax.plot(c[:, 0], c[:, 1], color=col, lw=1.0, label=f"line: {name}")
    ax.plot(pts[~used, 0], pts[~used, 1], ".", ms=1.5, color=C_BURR, label="rounded edges")
    fx = pts[floor[1], 0]
    for xw, ha, dx in ((fx.min(), "right", -2), (fx.max(), "left", 2)):
        ax.axvline(xw, color="0.5", lw=0.6, ls="--")
        ax.annotate(f"wall\nx = {xw:.2f} mm", (xw, 68.0), xytext=(dx, 0),
                    textcoords="offset points", ha=ha, va="center", fontsize=6.5, color="0.3")
    ax.set_title(f"(a) StripGroove row {GROOVE[1]}: 3 lines")
    ax.legend(loc="center left", bbox_to_anchor=(0.0, 0.62), frameon=False)
    ax = axes[1]
    pts = prof["prism"]
    res = fit_corner(pts, threshold=REAL_THRESHOLD["prism"], rng=SEED, min_face=8)
    _panel_fit(ax, pts, [res.inliers1, res.inliers2], res.lines, [C_FACE1, C_FACE2],
               ["face 1", "face 2"], None, f"(b) prism row {PRISM[1]}: fit_corner")
    _draw_cutter(ax, res)
    apex = res.corner
    sigma = float(res.corner_sigma.max())
    ax.annotate(f"apex ({apex[0]:.2f}, {apex[1]:.2f}) mm\n± {format_length(sigma)}", apex,
                xytext=(0, -50), textcoords="offset points", ha="center", fontsize=6.5,
                arrowprops=dict(arrowstyle="->", lw=0.6))
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="lower center", frameon=False, ncol=2)
    ax = axes[2]
    pts = prof["cylinder"]
    ht = fit_head_tail(pts, "line", "circle", threshold=REAL_THRESHOLD["cylinder"], rng=SEED)
    head = pts[:, 0] < ht.split_x
    ax.plot(pts[~ht.inliers, 0], pts[~ht.inliers, 1], ".", ms=1.5, color=C_OUT, label="outliers")
    ax.plot(pts[ht.inliers & head, 0], pts[ht.inliers & head, 1], ".", ms=1.0, color=C_FACE1)
    ax.plot(pts[ht.inliers & ~head, 0], pts[ht.inliers & ~head, 1], ".", ms=1.0, color=C_FACE2)
    c = _curve(ht.head.model)
    ax.plot(c[:, 0], c[:, 1], color=C_FACE1, lw=1.0, label="head: line (base plate)")
    c = _curve(ht.tail.model)
    r = ht.tail.model.params["r"]
    ax.plot(c[:, 0], c[:, 1], color=C_FACE2, lw=1.0, label=f"tail: circle, r = {r:.2f} mm")
    ax.axvline(ht.split_x, color="0.5", lw=0.6, ls="--", label=f"split, x = {ht.split_x:.2f} mm")
    ax.set_title(f"(c) cylinder row {CYLINDER[1]}: line + circle")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper left", frameon=False)
    for a in axes:
        a.set_xlabel("x (mm)")
        a.set_ylabel("z (mm)")
    return [save_png(fig, _out(out) / "fig13_real.png")]
