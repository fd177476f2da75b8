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
                colors=["#dcebf7", "#f4d9c6"])
    ax.contour(gx, gz, inside.astype(float), levels=[0.5], colors="k", linewidths=0.8)
    return inside


def _sensor_marker(ax, sensor, label="sensor"):
    ax.plot(*sensor, marker="v", color="k", ms=9, ls="none", label=label)


def fig05_panel_a(ax):

    p = synthetic_cases()["parting"]
    res = process_profile(p.x, p.z, p.valid, model="poly4", rng=SEED)
    pts = p.points
    sensor = default_sensor(pts)
    zlim = (pts[:, 1].min() - 3.0, sensor[1] + 1.0)
    xlim = (pts[:, 0].min(), pts[:, 0].max())
    _region_map(ax, [res.model], sensor, xlim, zlim)
    ax.plot(pts[::4, 0], pts[::4, 1], ".", ms=1.5, color="0.25", label="profile points")
    _sensor_marker(ax, sensor)
    sign = orientation(res.model, sensor)
    ax.text(0.03, 0.92, f"B: environment, f > 0 (sensor side)\nflip applied: {sign:+d}",
            transform=ax.transAxes, fontsize=8, va="top")
    ax.text(0.03, 0.08, "A: workpiece, f <= 0", transform=ax.transAxes, fontsize=8)
    ax.set(title="(a) one boundary (poly4 fit): sign set by the sensor", xlabel="x (mm)",
           ylabel="z (mm)", xlim=xlim, ylim=zlim)
    ax.legend(loc="upper right", fontsize=7)


def fig05_panel_b(ax):

    x, z, valid = real_prism_profile()
    faces = []
    for lo_hi in (PRISM_LEFT_X, PRISM_RIGHT_X):
        fit = ransac.ransac(_window(x, z, valid, lo_hi), "line", threshold=REAL_THRESHOLD, rng=SEED)
        faces.append(fit.model)
    sensor = (float(np.nanmean(x[valid])), float(np.nanmax(z) + 40.0))
    xlim, zlim = (-10.0, 26.0), (5.0, 35.0)
    _region_map(ax, faces, sensor, xlim, zlim)
    for face, lo_hi, colour in zip(faces, (PRISM_LEFT_X, PRISM_RIGHT_X), ("tab:blue", "tab:green")):
        line = face.evaluate(x_range=xlim, n=2)
        ax.plot(line[:, 0], line[:, 1], "--", color=colour, lw=1, label=f"f = 0, face fitted on x in {lo_hi}")
    keep = valid & (x > xlim[0]) & (x < xlim[1])
    ax.plot(x[keep], z[keep], ".", ms=3, color="0.2", label="real SICK profile (row 40)")
    ax.annotate("sensor above (z + 40 mm)", xy=(0.5, 0.97), xycoords="axes fraction", ha="center",
                va="top", fontsize=8)
    ax.text(5.0, 12.0, "workpiece:\nf1 <= 0 and f2 <= 0", fontsize=8, ha="center")
    ax.set(title="(b) two segments: the workpiece is where every f_i <= 0", xlabel="x (mm)",
           ylabel="z (mm)", xlim=xlim, ylim=zlim)
    ax.legend(loc="upper right", fontsize=7)


@figure("fig05_regions", paper="Fig. 5", notebook="04-burr-detection.py")
def fig05_regions(out=None):
    """Workpiece and environment regions of a fitted boundary (Fig. 5a) and of two faces (Fig. 5b)."""
    plt = _plt()
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.8))
    fig05_panel_a(axes[0])
    fig05_panel_b(axes[1])
    fig.tight_layout()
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
        ax_profile.plot(x[truth], z[truth], "o", ms=5, mfc="none", mec="tab:orange", mew=0.4,
                        label="planted burr")
    ax_profile.plot(x[normal], z[normal], ".", ms=1.5, color="0.55", label="profile")
    ax_profile.plot(x[b.mask], z[b.mask], ".", ms=2.5, color="tab:red", label="burr (f > eps)")
    if b.spikes.any():
        ax_profile.plot(x[b.spikes], z[b.spikes], "x", ms=5, color="tab:purple", label="spike (1-3 pts)")
    lo, hi = float(np.min(x[ok])), float(np.max(x[ok]))
    curve = result.model.evaluate(x_range=(lo, hi), n=800)
    ax_profile.plot(curve[:, 0], curve[:, 1], "-", color="tab:blue", lw=1,
                    label=f"nominal ({result.model_name})")
    gaps = ~valid
    if gaps.any():
        zmin = float(np.min(z[ok]))
        ax_profile.plot(x[gaps], np.full(gaps.sum(), zmin), "|", color="k", ms=4, label="dropout")
    for s in b.segments:
        ax_profile.axvspan(s.x_start, s.x_end, color="tab:red", alpha=0.12, lw=0)
    ax_profile.set(title=title, ylabel="z (mm)")
    ax_profile.legend(fontsize=6, loc="best")
    d = b.distance
    ax_residual.plot(x[ok], d[ok], ".", ms=1.5, color="0.4")
    ax_residual.plot(x[b.mask], d[b.mask], ".", ms=3, color="tab:red")
    ax_residual.axhline(b.eps, color="tab:red", lw=0.8, ls="--", label=f"eps = {b.eps * 1000:.0f} um")
    ax_residual.axhline(0.0, color="tab:blue", lw=0.8)
    # Scale to the burrs: spikes (often mm high) would flatten the residual plot.
    top = max(float(np.max(d[b.mask])) if b.mask.any() else 0.0, 3 * b.eps)
    if np.any(d[ok] > 1.1 * top):
        ax_residual.text(0.98, 0.02, "spikes above the axis are clipped", ha="right",
                         transform=ax_residual.transAxes, fontsize=6, color="tab:purple")
    ax_residual.set(xlabel="x (mm)", ylabel="f (mm, + sensor side)",
                    ylim=(-4 * b.eps, 1.1 * top))
    t = b.test
    ax_residual.text(0.02, 0.95, f"{len(b.segments)} burr(s), {int(b.spikes.sum())} spike pt(s)\n"
                     f"longest run {t.statistic}, p = {t.pvalue:.2g}", transform=ax_residual.transAxes,
                     fontsize=7, va="top")
    ax_residual.legend(fontsize=6, loc="upper right")


@figure("fig06_burrs", paper="Fig. 6", notebook="04-burr-detection.py")
def fig06_burrs(out=None):
    """Automatic burr detection: processed edge, parting line, and a real profile with planted burrs."""

    plt = _plt()
    cases = synthetic_cases()
    fig, axes = plt.subplots(2, 3, figsize=(15, 7), sharex="col",
                             gridspec_kw={"height_ratios": [2, 1]})
    edge = cases["edge"]
    res = process_profile(edge.x, edge.z, edge.valid, model="corner", sensor=edge.sensor, rng=SEED)
    plot_burr_detection(axes[0, 0], axes[1, 0], edge.x, edge.z, edge.valid, res,
                        "(a) processed edge: corner fit", truth=edge.burr)
    part = cases["parting"]
    res = process_profile(part.x, part.z, part.valid, model="poly4", sensor=part.sensor, rng=SEED)
    plot_burr_detection(axes[0, 1], axes[1, 1], part.x, part.z, part.valid, res,
                        "(b) parting line / riser: poly4 fit", truth=part.burr)
    x, z, valid, truth = planted_real_profile()
    res = process_profile(x, z, valid, model="poly4", threshold=REAL_THRESHOLD, rng=SEED)
    plot_burr_detection(axes[0, 2], axes[1, 2], x, z, valid, res,
                        "(c) real SICK top face + planted burrs: poly4", truth=truth)
    fig.tight_layout()
    return [save_png(fig, _out(out) / "fig06_burrs.png")]


def plot_cutter(ax, path, every=10, colour="tab:green", label=None):
    """Draw cutter discs (radius r) at every ``every``-th pose and the tool axes."""
    from matplotlib.patches import Circle

    pts = path.points
    if len(pts) == 0:
        return
    ax.plot(path.centres[:, 0], path.centres[:, 1], "-", color=colour, lw=1,
            label=label or f"cutter centre ({path.mode})")
    for k in range(0, len(pts), every):
        if path.mode == "flank":
            ax.add_patch(Circle(path.centres[k], path.radius, fill=False, color=colour, lw=0.6,
                                alpha=0.7))
        ax.annotate("", xy=path.points[k, :2] + path.points[k, 2:] * 1.5, xytext=path.points[k, :2],
                    arrowprops=dict(arrowstyle="->", color=colour, lw=0.6))


@figure("fig07_toolpath", paper="Fig. 7", notebook="05-trajectory.py")
def fig07_toolpath(out=None):
    """Cutter placement: convex edge, parting line (flank and end), real concave corner."""

    plt = _plt()
    cases = synthetic_cases()
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2))

    edge = cases["edge"]
    res = process_profile(edge.x, edge.z, edge.valid, model="corner", sensor=edge.sensor, rng=SEED)
    ax = axes[0]
    ax.plot(edge.x[edge.valid], edge.z[edge.valid], ".", ms=1, color="0.6", label="profile")
    ax.plot(edge.x[res.burrs.mask], edge.z[res.burrs.mask], ".", ms=2.5, color="tab:red", label="burr")
    curve = res.model.evaluate(x_range=edge.x_range, n=400)
    ax.plot(curve[:, 0], curve[:, 1], color="tab:blue", lw=1, label="nominal (corner)")
    plot_cutter(ax, res.toolpath, every=8)
    ok = gouge_check(res.toolpath, res.model)
    ax.set(title=f"(a) workpiece edge: flank path over the burrs + 1 mm lead,\n"
                 f"{len(res.toolpath)} poses, rolling round the vertex; gouge check "
                 f"{'ok' if ok else 'FAILED'}",
           xlabel="x (mm)", ylabel="z (mm)", aspect="equal")
    ax.legend(fontsize=7, loc="lower left")

    part = cases["parting"]
    res = process_profile(part.x, part.z, part.valid, model="poly4", sensor=part.sensor, rng=SEED)
    ranges = [(s.x_start, s.x_end) for s in res.burrs.segments]
    end = cutter_path(res.model, sensor=part.sensor, mode="end", x_ranges=ranges,
                      points=part.points, radius=3.0)
    ax = axes[1]
    ax.plot(part.x[part.valid], part.z[part.valid], ".", ms=1, color="0.6", label="profile")
    ax.plot(part.x[res.burrs.mask], part.z[res.burrs.mask], ".", ms=2.5, color="tab:red", label="burr")
    curve = res.model.evaluate(x_range=part.x_range, n=400)
    ax.plot(curve[:, 0], curve[:, 1], color="tab:blue", lw=1, label="nominal (poly4)")
    plot_cutter(ax, res.toolpath, every=6, label="flank: centre = foot + r n1")
    for k in range(0, len(end), 20):
        tcp, axis = end.points[k, :2], end.points[k, 2:]
        tangent = np.array([axis[1], -axis[0]])
        body = np.array([tcp - 3 * tangent, tcp - 3 * tangent + 4 * axis, tcp + 3 * tangent + 4 * axis,
                         tcp + 3 * tangent, tcp - 3 * tangent])
        ax.plot(body[:, 0], body[:, 1], color="tab:orange", lw=0.5, alpha=0.7)
    ax.plot([], [], color="tab:orange", lw=0.8, label="end: bottom on contour, axis = n")
    ax.set(title=f"(b) parting line / riser: 6 mm end mill, step 0.1 mm,\n"
                 f"flank ({len(res.toolpath)} poses) and end ({len(end)} poses) placements",
           xlabel="x (mm)", ylabel="z (mm)",
           aspect="equal")
    ax.legend(fontsize=6, loc="lower left", framealpha=0.5)

    x, z, valid = real_prism_profile()
    keep = (x > PRISM_BASE_X[0]) & (x < PRISM_BASE_X[1])
    res = process_profile(x[keep], z[keep], valid[keep], model="corner", threshold=REAL_THRESHOLD,
                          rng=SEED)
    pts = np.column_stack([x[keep & valid], z[keep & valid]])
    whole = cutter_path(res.model, sensor=res.sensor, whole=True, points=pts, radius=3.0, step=0.1)
    ax = axes[2]
    ax.plot(pts[:, 0], pts[:, 1], ".", ms=3, color="0.3", label="real SICK profile (row 40)")
    curve = res.model.evaluate(x_range=PRISM_BASE_X, n=400)
    ax.plot(curve[:, 0], curve[:, 1], color="tab:blue", lw=1, label="nominal (corner fit)")
    plot_cutter(ax, whole, every=15, label="whole-contour flank path")
    ok = gouge_check(whole, res.model)
    ax.set(title=f"(c) real concave corner (SICK prism on its plate):\nthe cutter stops "
                 f"touching both faces; gouge check {'ok' if ok else 'FAILED'}",
           xlabel="x (mm)", ylabel="z (mm)", aspect="equal")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return [save_png(fig, _out(out) / "fig07_toolpath.png", dpi=110)]
