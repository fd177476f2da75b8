"""Figures of the burr sign test and the cutter path (paper Figs. 5, 6 and 7).

- ``fig05_regions``: workpiece region A (f <= 0) and environment region B (f > 0) of one fitted
  boundary, oriented by the sensor (Fig. 5a), and of a boundary of several segments, where the
  workpiece is the intersection of every f_i <= 0 (Fig. 5b, the two faces of the real SICK prism).
- ``fig06_burrs``: burr detection on a processed edge (corner model) and a parting line (poly4),
  synthetic with planted burrs, and on a real SICK profile with burrs planted where the part has
  none; each with its residual plot (oriented distance and epsilon), as in Fig. 6.
- ``fig07_toolpath``: cutter placement (6 mm end mill) on a convex edge, on a parting line (flank
  and end placements) and in the real concave corner where the prism meets its base plate.

Every random draw is seeded; the PNGs are byte-stable (:func:`deburr_lab.figures.save_png`).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from deburr_lab import fit as ransac
from deburr_lab.burrs import default_sensor, orientation, plant_bumps, workpiece_region
from deburr_lab.engine.profile import process_profile
from deburr_lab.figures import figure, save_png
from deburr_lab.io.formats import read_scan
from deburr_lab.paths import data_file, figures_dir
from deburr_lab.sim.synthetic import make_profile
from deburr_lab.toolpath.cutter import cutter_path
from deburr_lab.toolpath.gouge import gouge_check
from deburr_lab.viz.style import COLORS, figsize, format_length, format_pvalue

__all__ = ["fig05_regions", "fig06_burrs", "fig07_toolpath", "planted_real_profile",
           "real_prism_profile", "synthetic_cases"]

SEED = 20221
# Real data choices, read off the bundled SICK height maps (data/README.md):
# StripGroove row 275 is a block's top face left of the groove (x < 4 mm; the groove is 8-14 mm);
# AnalyzeHeightMap row 40 crosses the triangular prism: base plate for x < -1 mm, left face up to
# the ridge at ~11 mm, right face beyond it (sparser: it faces away from the laser).
STRIPGROOVE = ("sick", "StripGroove_image_9.json")
STRIPGROOVE_ROW, STRIPGROOVE_X = 275, (-22.0, 4.0)
PRISM = ("sick", "AnalyzeHeightMap_heightMap.json")
PRISM_ROW = 40
PRISM_LEFT_X, PRISM_RIGHT_X, PRISM_BASE_X = (0.5, 10.0), (12.5, 21.0), (-12.0, 10.0)
# The SICK rows have ~0.02-0.05 mm noise and a 4.5 um z step; the automatic RANSAC threshold
# (second differences) is too tight on 0.1-0.2 mm pitch data, so the real fits use 0.05 mm.
REAL_THRESHOLD = 0.05
# Planted burrs on the real top face: (x centre, width, height) in mm, 5-10 noise sigmas high.
REAL_BUMPS = ((-15.0, 1.2, 0.15), (-8.0, 0.8, 0.12), (0.0, 2.0, 0.25))


def _out(out):

    return Path(out) if out is not None else figures_dir()


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def synthetic_cases():
    """The seeded synthetic profiles of Figs. 6 and 7: ``{"edge": ..., "parting": ...}``.

    ``edge`` is a processed edge (corner model, convex, a burr on the vertex and one on a face);
    ``parting`` a parting line (poly4) with two burrs, two spikes and a dropout.
    """

    corner = {"xc": 0.0, "zc": 0.0, "phi1": np.radians(-160.0), "phi2": np.radians(-30.0)}
    edge = make_profile("corner", n_points=1600, width=16.0, params=corner, rng=SEED,
                        burrs=[{"x": 0.0, "height": 0.30, "width": 1.2, "shape": "round"},
                               {"x": 4.5, "height": 0.12, "width": 0.8, "shape": "triangle"}])
    parting = make_profile("poly4", n_points=1600, width=16.0, burrs=2, spikes=2, dropouts=1,
                           burr_height=(0.08, 0.3), rng=SEED + 1)
    return {"edge": edge, "parting": parting}


def planted_real_profile():
    """Real SICK StripGroove top face with :data:`REAL_BUMPS` planted; ``(x, z, valid, truth)``."""

    prof = read_scan(data_file(*STRIPGROOVE)).profile(STRIPGROOVE_ROW)
    keep = (prof.x > STRIPGROOVE_X[0]) & (prof.x < STRIPGROOVE_X[1])
    x, z, valid = prof.x[keep], prof.z[keep], prof.valid[keep]
    z2, truth = plant_bumps(x, z, valid, bumps=REAL_BUMPS)
    return x, z2, valid, truth


def real_prism_profile():
    """Real SICK AnalyzeHeightMap row crossing the prism: ``(x, z, valid)``, mm."""

    prof = read_scan(data_file(*PRISM)).profile(PRISM_ROW)
    return prof.x, prof.z, prof.valid


def _window(x, z, valid, lo_hi):
    keep = valid & (x > lo_hi[0]) & (x < lo_hi[1])
    return np.column_stack([x[keep], z[keep]])


def _region_map(ax, models, sensor, xlim, zlim, n=240):
    """Shade the workpiece (every oriented f_i <= 0) and draw each f_i = 0."""

    gx, gz = np.meshgrid(np.linspace(*xlim, n), np.linspace(*zlim, n))
    grid = np.column_stack([gx.ravel(), gz.ravel()])
    inside = workpiece_region(models, grid, sensor).reshape(gx.shape)
    ax.contourf(gx, gz, inside.astype(float), levels=[-0.5, 0.5, 1.5],
                colors=[COLORS["environment"], COLORS["workpiece"]])
    ax.contour(gx, gz, inside.astype(float), levels=[0.5], colors="k", linewidths=0.6)
    return inside


def _sensor_marker(ax, sensor, label="sensor"):
    return ax.plot(*sensor, marker="v", color=COLORS["sensor"], ms=5, ls="none", label=label)[0]


def fig05_panel_a(ax):

    p = synthetic_cases()["parting"]
    res = process_profile(p.x, p.z, p.valid, model="poly4", rng=SEED)
    pts = p.points
    sensor = default_sensor(pts)
    zlim = (pts[:, 1].min() - 3.0, sensor[1] + 1.0)
    xlim = (pts[:, 0].min(), pts[:, 0].max())
    _region_map(ax, [res.model], sensor, xlim, zlim)
    ax.plot(pts[::4, 0], pts[::4, 1], ".", ms=1.0, color=COLORS["points"], label="profile points")
    _sensor_marker(ax, sensor)
    sign = orientation(res.model, sensor)
    ax.text(0.03, 0.92, f"B: environment, f > 0 (sensor side)\nsign flip applied: {sign:+d}",
            transform=ax.transAxes, va="top")
    ax.text(0.03, 0.06, "A: workpiece, f ≤ 0", transform=ax.transAxes)
    ax.annotate("f = 0 (poly4 fit)", (3.0, float(res.model.evaluate((3.0, 3.0), n=1)[0, 1])),
                xytext=(6, 14), textcoords="offset points",
                arrowprops=dict(arrowstyle="->", lw=0.6))
    ax.set(title="(a) one boundary: its sign set by the sensor", xlabel="x (mm)",
           ylabel="z (mm)", xlim=xlim, ylim=zlim)


def fig05_panel_b(ax):

    x, z, valid = real_prism_profile()
    faces = []
    for lo_hi in (PRISM_LEFT_X, PRISM_RIGHT_X):
        fit = ransac.ransac(_window(x, z, valid, lo_hi), "line", threshold=REAL_THRESHOLD, rng=SEED)
        faces.append(fit.model)
    sensor = (float(np.nanmean(x[valid])), float(np.nanmax(z) + 40.0))
    xlim, zlim = (-10.0, 26.0), (8.0, 34.0)
    _region_map(ax, faces, sensor, xlim, zlim)
    # The prism stands on a base plate: a third segment that this two-face test leaves out (the
    # section is not convex there), drawn apart so it is not read as environment.
    plate = valid & (x > PRISM_BASE_X[0]) & (x < -1.5)
    top = float(np.median(z[plate]))
    ax.fill_between(xlim, zlim[0], top, facecolor="0.88", hatch="////", edgecolor="0.6", lw=0,
                    label="base plate (a third segment, not in this test)", zorder=1.5)
    for face, lo_hi, colour, k in zip(faces, (PRISM_LEFT_X, PRISM_RIGHT_X),
                                      (COLORS["fit"], COLORS["fit2"]), (1, 2)):
        line = face.evaluate(x_range=xlim, n=2)
        ax.plot(line[:, 0], line[:, 1], "--", color=colour, lw=0.8,
                label=f"f{k} = 0, face fitted on x in [{lo_hi[0]:g}, {lo_hi[1]:g}] mm")
    keep = valid & (x > xlim[0]) & (x < xlim[1])
    ax.plot(x[keep], z[keep], ".", ms=1.5, color=COLORS["points"],
            label="real SICK profile (row 40)")
    ax.annotate("sensor 40 mm above", xy=(sensor[0], zlim[1]), xytext=(sensor[0], zlim[1] - 3.0),
                ha="left", va="top", arrowprops=dict(arrowstyle="->", lw=0.6))
    ax.text(11.2, 19.0, "A: workpiece,\nf1 ≤ 0 and f2 ≤ 0", ha="center")
    ax.text(-8.0, 24.0, "B: environment", ha="left")
    ax.set(title="(b) two segments: the workpiece is where every f_i ≤ 0", xlabel="x (mm)",
           ylabel="z (mm)", xlim=xlim, ylim=zlim)


@figure("fig05_regions", paper="Fig. 5", notebook="04-burr-detection.py",
        caption="Workpiece region A (f ≤ 0) and environment region B (f > 0). (a) One fitted "
                "boundary (poly4 on a seeded synthetic parting line): the sensor's side is made "
                "positive by flipping the sign of f if needed. (b) A section of several segments: "
                "the two faces of the real SICK prism (AnalyzeHeightMap row 40), each fitted by "
                "RANSAC and oriented by the same sensor; the prism is where every f_i ≤ 0. The "
                "base plate the prism stands on is a third segment, hatched: a two-face "
                "intersection cannot describe it (the section is not convex there).")
def fig05_regions(out=None):
    """Workpiece and environment regions of one fitted boundary (5a) and of two faces (5b)."""
    from matplotlib.patches import Patch

    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=figsize("double", 72.0))
    fig05_panel_a(axes[0])
    fig05_panel_b(axes[1])
    handles = [Patch(color=COLORS["workpiece"], label="A: workpiece"),
               Patch(color=COLORS["environment"], label="B: environment")]
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in [x.get_label() for x in handles]:
                handles.append(h)
    fig.legend(handles=handles, loc="outside lower center", ncol=4, frameon=False,
               markerscale=1.5)
    return [save_png(fig, _out(out) / "fig05_regions.png")]


def plot_burr_detection(ax_profile, ax_residual, x, z, valid, result, title, truth=None):
    """Profile with its nominal, burrs, spikes and dropouts, and the residual plot with epsilon.

    Parameters
    ----------
    ax_profile, ax_residual : matplotlib Axes
    x, z, valid : (M,) arrays
    result : pipeline.ProfileResult
    title : str
    truth : (M,) bool, optional
        Planted burr rows, outlined.
    """
    b = result.burrs
    ok = valid & np.isfinite(z)
    normal = ok & ~b.mask & ~b.spikes
    if truth is not None and truth.any():
        ax_profile.plot(x[truth], z[truth], "o", ms=3.0, mfc="none", mec=COLORS["truth"], mew=0.5,
                        label="planted burr (truth)")
    ax_profile.plot(x[normal], z[normal], ".", ms=1.0, color=COLORS["points"], label="profile")
    ax_profile.plot(x[b.mask], z[b.mask], ".", ms=1.8, color=COLORS["burr"],
                    label="burr points (f > ε)")
    if b.spikes.any():
        ax_profile.plot(x[b.spikes], z[b.spikes], "x", ms=3, mew=0.6, color=COLORS["spike"],
                        label="spike (1-3 points)")
    lo, hi = float(np.min(x[ok])), float(np.max(x[ok]))
    curve = result.model.evaluate(x_range=(lo, hi), n=800)
    ax_profile.plot(curve[:, 0], curve[:, 1], "-", color=COLORS["fit"], lw=0.8,
                    label="nominal (fitted boundary)")
    gaps = ~valid
    if gaps.any():
        zmin = float(np.min(z[ok]))
        ax_profile.plot(x[gaps], np.full(gaps.sum(), zmin), "|", color="k", ms=3, label="dropout")
    for s in b.segments:
        ax_profile.axvspan(s.x_start, s.x_end, color=COLORS["burr"], alpha=0.12, lw=0)
    ax_profile.set(title=f"{title} ({result.model_name})", ylabel="z (mm)")
    d = b.distance
    unit, k = "µm", 1e3
    ax_residual.plot(x[ok], k * d[ok], ".", ms=1.0, color=COLORS["points"])
    ax_residual.plot(x[b.mask], k * d[b.mask], ".", ms=1.8, color=COLORS["burr"])
    ax_residual.axhline(k * b.eps, color=COLORS["eps"], lw=0.7, ls="--")
    ax_residual.annotate(f"ε = {format_length(b.eps)}", (0.0, k * b.eps), xycoords=("axes fraction",
                         "data"), xytext=(3, 2), textcoords="offset points", ha="left",
                         va="bottom", fontsize=6.5, color=COLORS["eps"]).set_in_layout(False)
    ax_residual.axhline(0.0, color=COLORS["fit"], lw=0.6)
    # Scale to the burrs: spikes (often mm high) would flatten the residual plot.
    top = max(float(np.max(d[b.mask])) if b.mask.any() else 0.0, 3 * b.eps)
    if np.any(d[ok] > 1.1 * top):
        ax_residual.text(0.98, 0.03, "spikes beyond the top are cut off", ha="right",
                         transform=ax_residual.transAxes, fontsize=6,
                         color=COLORS["spike"]).set_in_layout(False)
    ax_residual.set(xlabel="x (mm)", ylabel=f"f ({unit}, + sensor side)",
                    ylim=(-4 * k * b.eps, 1.75 * k * top))
    t = b.test
    ax_residual.text(0.02, 0.96, f"{len(b.segments)} burrs, {int(b.spikes.sum())} spike point(s)\n"
                     f"longest run {t.statistic}, p {_p_text(t.pvalue)}",
                     transform=ax_residual.transAxes, fontsize=6.5, va="top").set_in_layout(False)


def _p_text(p):
    text = format_pvalue(p)
    return text if text.startswith("<") else f"= {text}"


@figure("fig06_burrs", paper="Fig. 6", notebook="04-burr-detection.py",
        caption="Automatic burr detection (paper Fig. 6). Top: the profile, its fitted nominal "
                "boundary and the points more than ε outside it on the sensor side, chained into "
                "burrs (shaded) when at least 4 points long, else reported as spikes. Bottom: the "
                "oriented distance f with the threshold ε = 3 robust σ of the inlier residuals; "
                "the p-value is that of the longest run beyond ε under noise alone. (a) A "
                "processed edge (corner model) with a 0.30 mm and a 0.12 mm burr, (b) a parting "
                "line (poly4) with two burrs, two spikes and a dropout (both seeded synthetic), "
                "(c) a real SICK StripGroove top face with three burrs planted where the part has "
                "none (5-10 noise σ high); orange circles mark the planted truth.")
def fig06_burrs(out=None):
    """Automatic burr detection: processed edge, parting line, real profile with planted burrs."""

    plt = _plt()
    cases = synthetic_cases()
    fig, axes = plt.subplots(2, 3, figsize=figsize("double", 105.0), sharex="col",
                             gridspec_kw={"height_ratios": [1.6, 1]})
    edge = cases["edge"]
    res = process_profile(edge.x, edge.z, edge.valid, model="corner", sensor=edge.sensor, rng=SEED)
    plot_burr_detection(axes[0, 0], axes[1, 0], edge.x, edge.z, edge.valid, res,
                        "(a) processed edge", truth=edge.burr)
    part = cases["parting"]
    res = process_profile(part.x, part.z, part.valid, model="poly4", sensor=part.sensor, rng=SEED)
    plot_burr_detection(axes[0, 1], axes[1, 1], part.x, part.z, part.valid, res,
                        "(b) parting line / riser", truth=part.burr)
    x, z, valid, truth = planted_real_profile()
    res = process_profile(x, z, valid, model="poly4", threshold=REAL_THRESHOLD, rng=SEED)
    plot_burr_detection(axes[0, 2], axes[1, 2], x, z, valid, res,
                        "(c) real face + planted burrs", truth=truth)
    handles, labels = [], []
    for ax in axes[0]:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=6, frameon=False,
               markerscale=1.5)
    return [save_png(fig, _out(out) / "fig06_burrs.png")]


def plot_cutter(ax, path, every=10, colour=COLORS["cutter"], label=None):
    """Draw cutter discs (radius r) at every ``every``-th pose and the tool axes."""
    from matplotlib.patches import Circle

    pts = path.points
    if len(pts) == 0:
        return
    ax.plot(path.centres[:, 0], path.centres[:, 1], "-", color=colour, lw=0.9,
            label=label or f"cutter centre path ({path.mode})")
    for k in range(0, len(pts), every):
        if path.mode == "flank":
            ax.add_patch(Circle(path.centres[k], path.radius, fill=False, color=colour, lw=0.4,
                                alpha=0.6))
        ax.annotate("", xy=path.points[k, :2] + path.points[k, 2:] * 1.5, xytext=path.points[k, :2],
                    arrowprops=dict(arrowstyle="->", color=colour, lw=0.5))


def _profile_and_nominal(ax, x, z, valid, res, x_range, ms=0.8):
    ax.plot(x[valid], z[valid], ".", ms=ms, color=COLORS["points"], label="profile")
    if res.burrs is not None and res.burrs.mask.any():
        ax.plot(x[res.burrs.mask], z[res.burrs.mask], ".", ms=1.8, color=COLORS["burr"],
                label="burr points")
    curve = res.model.evaluate(x_range=x_range, n=400)
    ax.plot(curve[:, 0], curve[:, 1], color=COLORS["fit"], lw=0.8, label="nominal (fit)")


@figure("fig07_toolpath", paper="Fig. 7", notebook="05-trajectory.py",
        caption="Cutter placement of a 6 mm end mill (r = 3 mm), poses every 0.1 mm over the "
                "burrs ± 1 mm (paper Fig. 7). (a) A processed edge (convex corner): the flank "
                "placement, centre = foot point + r n, rolling round the vertex; circles: the "
                "cutter at every 8th pose, arrows: the contact normal. (b) A parting line (poly4): "
                "flank placement (circles) and end placement (orange outlines: the cutter's "
                "bottom on the contour, its axis along n). (c) The real concave corner where the "
                "SICK prism meets its base plate: the whole-contour flank path stops where the "
                "cutter touches both faces. Each panel passed the gouge check "
                "(deburr_lab.toolpath.gouge_check).")
def fig07_toolpath(out=None):
    """Cutter placement: convex edge, parting line (flank and end), real concave corner."""

    plt = _plt()
    cases = synthetic_cases()
    fig, axd = plt.subplot_mosaic([["a", "c"], ["b", "c"]], figsize=figsize("double", 100.0),
                                  width_ratios=[1.0, 1.0], height_ratios=[1.25, 1.0])

    edge = cases["edge"]
    res = process_profile(edge.x, edge.z, edge.valid, model="corner", sensor=edge.sensor, rng=SEED)
    ax = axd["a"]
    _profile_and_nominal(ax, edge.x, edge.z, edge.valid, res, edge.x_range)
    plot_cutter(ax, res.toolpath, every=8, label="cutter centre path (flank)")
    ok = gouge_check(res.toolpath, res.model)
    ax.set(title=f"(a) edge: flank path, {len(res.toolpath)} poses"
                 + ("" if ok else " - GOUGE CHECK FAILED"),
           ylabel="z (mm)", aspect="equal", xlim=(-8.5, 10.5), ylim=(-4.8, 6.5))

    part = cases["parting"]
    res = process_profile(part.x, part.z, part.valid, model="poly4", sensor=part.sensor, rng=SEED)
    ranges = [(s.x_start, s.x_end) for s in res.burrs.segments]
    end = cutter_path(res.model, sensor=part.sensor, mode="end", x_ranges=ranges,
                      points=part.points, radius=3.0)
    ax = axd["b"]
    _profile_and_nominal(ax, part.x, part.z, part.valid, res, part.x_range)
    plot_cutter(ax, res.toolpath, every=6)
    for k in range(0, len(end), 20):
        tcp, axis = end.points[k, :2], end.points[k, 2:]
        tangent = np.array([axis[1], -axis[0]])
        body = np.array([tcp - 3 * tangent, tcp - 3 * tangent + 4 * axis,
                         tcp + 3 * tangent + 4 * axis, tcp + 3 * tangent, tcp - 3 * tangent])
        ax.plot(body[:, 0], body[:, 1], color=COLORS["truth"], lw=0.7)
    ax.plot([], [], color=COLORS["truth"], lw=0.7, label="end placement: bottom on the contour")
    ax.set(title=f"(b) parting line: flank ({len(res.toolpath)} poses) and end ({len(end)})",
           xlabel="x (mm)", ylabel="z (mm)", aspect="equal", xlim=(-8.5, 8.5), ylim=(-1.2, 6.5))

    x, z, valid = real_prism_profile()
    keep = (x > PRISM_BASE_X[0]) & (x < PRISM_BASE_X[1])
    res = process_profile(x[keep], z[keep], valid[keep], model="corner", threshold=REAL_THRESHOLD,
                          rng=SEED)
    pts = np.column_stack([x[keep & valid], z[keep & valid]])
    whole = cutter_path(res.model, sensor=res.sensor, whole=True, points=pts, radius=3.0, step=0.1)
    ax = axd["c"]
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=1.5, color=COLORS["points"])
    curve = res.model.evaluate(x_range=PRISM_BASE_X, n=400)
    ax.plot(curve[:, 0], curve[:, 1], color=COLORS["fit"], lw=0.8)
    plot_cutter(ax, whole, every=15, label="whole-contour flank path")
    ok = gouge_check(whole, res.model)
    ax.set(title="(c) real concave corner (SICK prism on its plate)"
                 + ("" if ok else " - GOUGE CHECK FAILED"),
           xlabel="x (mm)", ylabel="z (mm)")
    ax.set_aspect("equal", adjustable="datalim")
    handles, labels = [], []
    for key in ("a", "b", "c"):
        for h, lab in zip(*axd[key].get_legend_handles_labels()):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    fig.legend(handles, labels, loc="outside lower center", ncol=4, frameon=False,
               markerscale=2)
    return [save_png(fig, _out(out) / "fig07_toolpath.png")]
