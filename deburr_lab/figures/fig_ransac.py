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
C_FACE1, C_FACE2, C_OUT, C_BURR, C_PTS = "C0", "C2", "0.7", "C3", "0.35"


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


def _mark_burr(ax, prof):
    truth = prof.burr[prof.valid]
    pts = prof.points
    ax.plot(pts[truth, 0], pts[truth, 1], ".", ms=2.5, color=C_BURR, label="planted burr")


@figure("fig04_scans", paper="Fig. 4", notebook="03-ransac-fitting.py")
def fig04_scans(out=None):
    """Contour scans with the burr at the centre of the scan (processed edge, parting line)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.2))
    for ax, prof, title in ((axes[0], edge_profile(0.0), "(a) processed edge"),
                            (axes[1], parting_profile(0.0), "(b) parting line / riser")):
        pts = prof.points
        sensor = _sensor_of(prof)
        top = float(np.nanmax(pts[:, 1]))
        lo, hi = prof.x_range
        # The laser fan (shortened: the sensor stands ~73 mm above the part).
        apex = np.array([0.5 * (lo + hi), top + 12.0])
        for xe in (lo, hi):
            z_end = pts[np.argmin(np.abs(pts[:, 0] - xe)), 1]
            ax.plot([apex[0], xe], [apex[1], z_end], color="C1", lw=0.8, alpha=0.6)
        ax.plot(*apex, marker="v", color="C1", ms=9, label=f"sensor (at z = {sensor[1]:.0f} mm)")
        ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.2, color=C_PTS, label="profile (3,200 points)")
        _mark_burr(ax, prof)
        ax.axvline(0.5 * (lo + hi), color="0.6", lw=0.6, ls=":")
        ax.set_title(f"{title}: burr at the scan centre")
        ax.set_xlabel("x (mm)")
        ax.set_ylabel("z (mm)")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(loc="lower center", fontsize=7, frameon=False)
    fig.tight_layout()
    return [save_png(fig, _out(out) / "fig04_scans.png")]


def _curve(model):
    """Points along a fitted model over the extent of its inliers."""
    if getattr(model, "name", "") != "line" and getattr(model, "x_range", None) is not None:
        return model.evaluate(x_range=model.x_range)
    return model.evaluate()


def _panel_fit(ax, pts, inl_sets, models, colors, labels, burr, title, note):
    used = np.zeros(pts.shape[0], bool)
    for inl in inl_sets:
        used |= inl
    ax.plot(pts[~used, 0], pts[~used, 1], ".", ms=1.5, color=C_OUT, label="outliers")
    for inl, model, col, lab in zip(inl_sets, models, colors, labels):
        ax.plot(pts[inl, 0], pts[inl, 1], ".", ms=1.2, color=col, alpha=0.5)
        curve = _curve(model)
        ax.plot(curve[:, 0], curve[:, 1], "-", color=col, lw=1.4, label=lab)
    if burr is not None:
        burr, spikes = burr
        ax.plot(pts[burr, 0], pts[burr, 1], ".", ms=2.5, color=C_BURR, label="burr (f > eps)")
        ax.plot(pts[spikes, 0], pts[spikes, 1], "x", ms=3, color="C1", label="spikes")
    ax.set_title(title, fontsize=10)
    ax.text(0.02, 0.03, note, transform=ax.transAxes, fontsize=7, va="bottom")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.legend(loc="upper right", fontsize=7, frameon=False)


@figure("fig06_ransac", paper="Fig. 6", notebook="03-ransac-fitting.py")
def fig06_ransac(out=None, outlier_fraction=0.3):
    """RANSAC fits of a processed edge (two lines) and a parting line (poly4), burrs marked."""

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(11.0, 4.2))
    edge = edge_profile(outlier_fraction)
    pts = edge.points
    res = fit_corner(pts, rng=SEED)
    eps = res.threshold + 3.0 * edge.noise
    burr = _burr_mask(res.model, edge, eps)
    f1, f2 = res.fits
    _panel_fit(axes[0], pts, [res.inliers1, res.inliers2], res.lines, [C_FACE1, C_FACE2],
               ["face 1 (RANSAC line)", "face 2 (line on the rest)"], burr,
               "(a) processed edge: fit_corner",
               f"threshold {res.threshold * 1e3:.1f} um; iterations {f1.iterations} + "
               f"{f2.iterations} (t_max {f1.t_max}, {f2.t_max}); corner sigma "
               f"{res.corner_sigma.max() * 1e3:.2f} um")
    part = parting_profile(outlier_fraction)
    pts = part.points
    fit = ransac(pts, "poly4", rng=SEED)
    eps = fit.threshold + 3.0 * part.noise
    burr = _burr_mask(fit.model, part, eps)
    _panel_fit(axes[1], pts, [fit.inliers], [fit.model], [C_FACE1], ["poly4 (MSAC + LO)"], burr,
               "(b) parting line / riser: ransac(poly4)",
               f"threshold {fit.threshold * 1e3:.1f} um; iterations {fit.iterations} "
               f"(t_max {fit.t_max}); inliers {fit.n_inliers}/{len(pts)}")
    for ax in axes:
        ax.set_ylim(None, ax.get_ylim()[1] + 0.2 * np.ptp(ax.get_ylim()))
    fig.tight_layout()
    return [save_png(fig, _out(out) / "fig06_ransac.png")]


def _draw_cutter(ax, res, sensor=None, radius=TOOL_RADIUS):
    centre, concave = cutter_circle(res, radius, sensor)
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(centre[0] + radius * np.cos(t), centre[1] + radius * np.sin(t), color=C_BURR, lw=1.2,
            label=f"cutter, r = {radius:g} mm")
    ax.plot(*centre, "+", color=C_BURR, ms=8)
    return centre, concave


@figure("fig13_edge", paper="Fig. 13", notebook="03-ransac-fitting.py")
def fig13_edge(out=None, outlier_fraction=0.3):
    """Two-line processed edge: (a) contour, (b) first line, (c) second line, (d) cutter."""

    plt = _plt()
    prof = edge_profile(outlier_fraction, rng=SEED + 13)
    pts = prof.points
    res = fit_corner(pts, rng=SEED)
    l1, l2 = res.lines
    fig, axes = plt.subplots(2, 2, figsize=(10.0, 7.0), sharex=True, sharey=True)
    ax = axes[0, 0]
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.2, color=C_PTS)
    ax.set_title("(a) contour information", fontsize=10)
    ax = axes[0, 1]
    ax.plot(pts[~res.inliers1, 0], pts[~res.inliers1, 1], ".", ms=1.2, color=C_OUT)
    ax.plot(pts[res.inliers1, 0], pts[res.inliers1, 1], ".", ms=1.2, color=C_FACE1)
    c = l1.evaluate()
    ax.plot(c[:, 0], c[:, 1], color=C_FACE1, lw=1.4)
    ax.set_title(f"(b) first line: {res.inliers1.sum()} inliers", fontsize=10)
    ax = axes[1, 0]
    rest = ~res.inliers1
    ax.plot(pts[rest & ~res.inliers2, 0], pts[rest & ~res.inliers2, 1], ".", ms=1.2, color=C_OUT)
    ax.plot(pts[res.inliers2, 0], pts[res.inliers2, 1], ".", ms=1.2, color=C_FACE2)
    c = l2.evaluate()
    ax.plot(c[:, 0], c[:, 1], color=C_FACE2, lw=1.4)
    ax.set_title(f"(c) second line on the {rest.sum()} points left: {res.inliers2.sum()} inliers",
                 fontsize=10)
    ax = axes[1, 1]
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.0, color=C_PTS)
    v = res.corner
    for line, col in ((l1, C_FACE1), (l2, C_FACE2)):
        c = line.evaluate()
        ax.plot(c[:, 0], c[:, 1], color=col, lw=1.4)
    _draw_cutter(ax, res, _sensor_of(prof))
    sx, sz = res.corner_sigma * 1e3
    ax.plot(*v, "o", mfc="none", color="k", ms=7,
            label=f"corner ({v[0]:.4f}, {v[1]:.4f}) mm\nsigma ({sx:.2f}, {sz:.2f}) um")
    ax.set_title("(d) corner and cutter (6 mm)", fontsize=10)
    ax.legend(loc="lower center", fontsize=7, frameon=False)
    for a in axes.ravel():
        a.set_aspect("equal", adjustable="box")
    for a in axes[1]:
        a.set_xlabel("x (mm)")
    for a in axes[:, 0]:
        a.set_ylabel("z (mm)")
    fig.tight_layout()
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


@figure("fig13_real", paper="Figs. 6 and 13 (real SICK profiles)", notebook="03-ransac-fitting.py")
def fig13_real(out=None):
    """Real SICK profiles: groove walls (sequential lines), prism apex (corner + cutter),
    lying cylinder (head/tail split: line + circle)."""

    plt = _plt()
    prof = real_profiles()
    fig, axes = plt.subplots(1, 3, figsize=(14.0, 4.4))
    ax = axes[0]
    pts = prof["groove"]
    fits = fit_groove(pts)
    used = np.zeros(pts.shape[0], bool)
    for (model, mask), col in zip(fits, (C_FACE1, C_FACE2, "C4")):
        used |= mask
        ax.plot(pts[mask, 0], pts[mask, 1], ".", ms=1.5, color=col)
        c = model.evaluate()
        ax.plot(c[:, 0], c[:, 1], color=col, lw=1.2)
    ax.plot(pts[~used, 0], pts[~used, 1], ".", ms=2.0, color=C_BURR, label="rounded edges")
    # Groove walls: where the floor ends and where the top faces end.
    floor = min(fits, key=lambda f: f[0].evaluate()[:, 1].mean())
    fx = pts[floor[1], 0]
    for xw in (fx.min(), fx.max()):
        ax.axvline(xw, color="0.5", lw=0.8, ls="--")
    ax.set_title(f"(a) StripGroove row {GROOVE[1]}: 3 sequential lines; groove walls (floor ends,\n"
                 f"the walls are in the laser shadow) at x = {fx.min():.2f}, {fx.max():.2f} mm",
                 fontsize=9)
    ax.legend(loc="center left", fontsize=7, frameon=False)
    ax = axes[1]
    pts = prof["prism"]
    res = fit_corner(pts, threshold=REAL_THRESHOLD["prism"], rng=SEED, min_face=8)
    _panel_fit(ax, pts, [res.inliers1, res.inliers2], res.lines, [C_FACE1, C_FACE2],
               ["face 1", "face 2"], None,
               f"(b) prism row {PRISM[1]}: fit_corner, apex ({res.corner[0]:.2f}, "
               f"{res.corner[1]:.2f}) mm", f"apex sigma {res.corner_sigma.max() * 1e3:.1f} um")
    _draw_cutter(ax, res)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="lower center", fontsize=7, frameon=False)
    ax = axes[2]
    pts = prof["cylinder"]
    ht = fit_head_tail(pts, "line", "circle", threshold=REAL_THRESHOLD["cylinder"], rng=SEED)
    head = pts[:, 0] < ht.split_x
    ax.plot(pts[~ht.inliers, 0], pts[~ht.inliers, 1], ".", ms=2.0, color=C_OUT, label="outliers")
    ax.plot(pts[ht.inliers & head, 0], pts[ht.inliers & head, 1], ".", ms=1.5, color=C_FACE1)
    ax.plot(pts[ht.inliers & ~head, 0], pts[ht.inliers & ~head, 1], ".", ms=1.5, color=C_FACE2)
    c = _curve(ht.head.model)
    ax.plot(c[:, 0], c[:, 1], color=C_FACE1, lw=1.2, label="head: line (base plate)")
    c = _curve(ht.tail.model)
    r = ht.tail.model.params["r"]
    ax.plot(c[:, 0], c[:, 1], color=C_FACE2, lw=1.2, label=f"tail: circle, r = {r:.2f} mm")
    ax.axvline(ht.split_x, color="0.5", lw=0.8, ls="--")
    ax.set_title(f"(c) cylinder row {CYLINDER[1]}: head/tail split at x = {ht.split_x:.2f} mm",
                 fontsize=9)
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(loc="upper left", fontsize=7, frameon=False)
    for a in axes:
        a.set_xlabel("x (mm)")
        a.set_ylabel("z (mm)")
    fig.tight_layout()
    return [save_png(fig, _out(out) / "fig13_real.png")]
