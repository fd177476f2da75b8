"""The bicycle-fork case study (paper Sec. 3): Fig. 11, Fig. 12 and a 3D burr map.

All three figures come from one seeded run of :func:`deburr_lab.fork.run_case` (cached per
parameter set, so ``python -m deburr_lab.figures`` sweeps the fork once). 3D views are rendered
off screen with pyvista and placed in a matplotlib figure, so :func:`save_png` keeps the files
byte-stable.
"""
import functools
from pathlib import Path

import numpy as np

from deburr_lab.figures import figure, save_png
from deburr_lab.paths import figures_dir
from deburr_lab.sim import mesh_burrs
from deburr_lab.sim.fork import superellipse_ring
from deburr_lab.studies.fork import run_case
from deburr_lab.viz import render3d
from deburr_lab.viz.style import COLORS, burr_cmap, burr_norm, figsize, format_length, scale_bar

__all__ = ["fork_section_figure", "fork_before_after_figure", "fork_burr_map_figure", "fork_run"]

# One seeded run for every fork figure: sections every 1 mm (289 sections), 20 mm lead.
_DEFAULTS = dict(step=1.0, window=(-4.0, 4.0), model="cad", lead=20.0, radius=3.0, rng=2022)


@functools.lru_cache(maxsize=4)
def _cached_run(step, window, model, lead, radius, rng):

    return run_case(step=step, window=window, model=model, lead=lead, radius=radius, rng=rng,
                    keep=True, progress=False)


def fork_run(**params):
    """The (cached) fork run the figures use; ``params`` override :data:`_DEFAULTS`."""
    p = {**_DEFAULTS, **params}
    p["window"] = tuple(p["window"])
    return _cached_run(p["step"], p["window"], p["model"], p["lead"], p["radius"], p["rng"])


def _out(out):

    return figures_dir() if out is None else Path(out)


def _pick_section(run, section):
    if section is not None:
        return int(section)
    r = run.result
    k = np.flatnonzero(r.burr & r.ok)
    # the section whose flash is closest to 0.75 mm: a clear burr, far from the gap
    return int(k[np.argmin(np.abs(r.height[k] - 0.75))]) if len(k) else 0


def fork_section_figure(run, section=None):
    """Fig. 11: (a) the CAD cross-section with the scanned window, (b) scan, fit and burr with the
    oriented distance and epsilon below, (c) the cutter placed on the fitted contour at the burr."""
    import matplotlib.pyplot as plt


    k = _pick_section(run, section)
    case, r = run.case, run.result
    res = r.results[k]
    prm = case.section_params()[k]
    x, z, valid = run.x[k], run.z[k], run.valid[k]
    lo, hi = -4.0, 4.0
    win = valid & (x >= lo) & (x <= hi)
    fig = plt.figure(figsize=figsize("double", 70.0))
    grid = fig.add_gridspec(2, 3, width_ratios=[1, 1.4, 1.15], height_ratios=[1.7, 1])
    ax = fig.add_subplot(grid[:, 0])
    ring = superellipse_ring(prm["a"], prm["b"], prm["p"], 512)
    ax.fill(ring[:, 0] + prm["xc"], ring[:, 1] + prm["zc"], color="0.88", ec="0.3", lw=0.6,
            label="CAD section")
    ax.plot(x[valid], z[valid], ".", ms=0.6, color=COLORS["fit"], label="laser profile")
    ax.axvspan(lo, hi, color=COLORS["truth"], alpha=0.15, lw=0, label="processed window")
    ax.annotate("parting line\n(u = a)", (0, 0), (-3.5, -7), arrowprops=dict(arrowstyle="->",
                lw=0.6))
    ax.set_aspect("equal")
    ax.set_title(f"(a) section {k}, s = {case.s[k]:.0f} mm")
    ax.set_xlabel("x across the parting line (mm)")
    ax.set_ylabel("z towards the sensor (mm)")
    ax.legend(loc="lower center")

    ax = fig.add_subplot(grid[0, 1])
    burr = res.burrs.mask[win]
    pts_x, pts_z = x[win], z[win]
    ax.plot(pts_x[~burr], pts_z[~burr], ".", ms=1.0, color=COLORS["points"], label="profile")
    ax.plot(pts_x[burr], pts_z[burr], ".", ms=1.5, color=COLORS["burr"], label="burr points")
    fit = res.model.evaluate((lo, hi), n=400)
    ax.plot(fit[:, 0], fit[:, 1], "-", color=COLORS["fit"], lw=0.8,
            label=f"RANSAC {res.model_name}")
    ax.set_xlim(-2.5, 2.5)
    ax.set_ylim(-0.3, 1.1)
    ax.set_ylabel("z (mm)")
    ax.tick_params(labelbottom=False)
    ax.set_title(f"(b) burr {format_length(r.height[k])} high "
                 f"(planted {format_length(run.true_height[k])})")
    ax.legend(loc="upper left")
    ax_f = fig.add_subplot(grid[1, 1], sharex=ax)
    eps = res.burrs.eps
    d = res.burrs.distance[win]
    ok = np.isfinite(d)
    ax_f.plot(pts_x[ok & ~burr], 1e3 * d[ok & ~burr], ".", ms=1.0, color=COLORS["points"])
    ax_f.axhline(1e3 * eps, color=COLORS["eps"], lw=0.7, ls="--")
    ax_f.axhline(0.0, color=COLORS["fit"], lw=0.6)
    ax_f.annotate(f"ε = {format_length(eps)}", (0.0, 1e3 * eps),
                  xycoords=("axes fraction", "data"),
                  xytext=(3, 2), textcoords="offset points", color=COLORS["eps"], fontsize=6.5)
    ax_f.annotate("burr points far above", (0.5, 1.0), xycoords="axes fraction", xytext=(0, -2),
                  textcoords="offset points", ha="center", va="top", fontsize=6.5,
                  color=COLORS["burr"])
    ax_f.set_ylim(-4 * 1e3 * eps, 5 * 1e3 * eps)
    ax_f.set_xlabel("x (mm)")
    ax_f.set_ylabel("f (µm)")

    ax = fig.add_subplot(grid[:, 2])
    ax.plot(pts_x, pts_z, ".", ms=1.0, color=COLORS["points"])
    ax.plot(fit[:, 0], fit[:, 1], "-", color=COLORS["fit"], lw=0.8)
    c = r.centre_local[k]
    n = r.normal_local[k]
    foot = c - r.radius * n
    circle = plt.Circle(c, r.radius, fill=False, ec=COLORS["cutter"], lw=1.0,
                        label=f"cutter (flank, r = {r.radius:g} mm)")
    ax.add_patch(circle)
    ax.plot(*c, "+", color=COLORS["cutter"], ms=6)
    ax.annotate("", c, foot, arrowprops=dict(arrowstyle="<-", color=COLORS["cutter"], lw=0.7))
    # the cutter trajectory: neighbouring sections' centres, drawn in this section's plane
    ax.plot(r.centre_local[max(0, k - 20):k + 21, 0], r.centre_local[max(0, k - 20):k + 21, 1],
            ".", ms=1.5, color=COLORS["fit2"], label="centres, sections k ± 20")
    ax.set_aspect("equal")
    ax.set_xlim(-5, 5)
    ax.set_ylim(-1.5, 7.5)
    gap = run.surface_distance[k] - r.radius
    ax.set_title(f"(c) cutter: centre - r = {format_length(gap)}")
    ax.set_xlabel("x (mm)")
    ax.set_ylabel("z (mm)")
    ax.legend(loc="upper left")
    return fig


def _pv_mesh(mesh):
    pv = render3d.pyvista()

    faces = np.column_stack([np.full(len(mesh.faces), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices, dtype=float), faces)


def _render(meshes, camera, size=(900, 700), marks=()):
    """Render ``[(trimesh, colour), ...]`` off screen with a parallel projection.

    ``camera`` is ``{"view": (3,), "up": (3,), "zoom": float}`` (whole scene, looking along
    -view) or ``{"focus": (3,), "direction": (3,), "up": (3,), "height": mm}`` (a close-up).

    Returns
    -------
    image : (H, W, 3) uint8
    pixels_per_mm : float
        Image scale (one scale everywhere: parallel projection), for a scale bar.
    marks : (K, 2) float
        Pixel positions of the world points ``marks``.
    """
    pv = render3d.pyvista()
    plotter = pv.Plotter(off_screen=True, window_size=size)
    plotter.set_background("white")
    for mesh, colour in meshes:
        plotter.add_mesh(_pv_mesh(mesh), color=colour, smooth_shading=True)
    _set_camera(plotter, camera)
    img = plotter.screenshot(return_img=True)
    scale = render3d.pixels_per_mm(plotter)
    pix = render3d.world_to_pixel(plotter, marks) if len(marks) else np.zeros((0, 2))
    plotter.close()
    return img, scale, pix


def _set_camera(plotter, camera):
    if "view" in camera:
        plotter.enable_parallel_projection()
        plotter.view_vector(camera["view"], viewup=camera["up"])
        plotter.reset_camera()
        plotter.camera.zoom(camera.get("zoom", 1.0))
    else:
        render3d.parallel_camera(plotter, camera["focus"], camera["direction"], camera["up"],
                                 camera["height"])


# Whole fork seen from the scanned (+X) side, crown up; close-up on a stretch of tall flash.
_FULL_VIEW = {"view": (1.0, 0.35, 0.0), "up": (0.0, 0.0, -1.0), "zoom": 1.7}
_CLOSE_UP_HEIGHT = 5.0   # mm of the close-up panels: a 0.9 mm flash fills a fifth of them


def _close_up(blade, s):
    """Side view of the flash at arc length ``s``: looking across the path, a little from
    outside, so the fin stands up against the blade's silhouette."""
    t = blade.t_at_arclength([s])
    F = blade.frames(t)[0]
    across, tangent, up = F[:3, 0], F[:3, 1], F[:3, 2]
    return {"focus": F[:3, 3] + 0.6 * up, "direction": across + 0.45 * up, "up": up,
            "height": _CLOSE_UP_HEIGHT}


def _fins(run, heights):
    """Fin bodies of the scanned side rebuilt with ``heights`` at the truth stations."""

    truth = run.case.truth[0]
    F = run.case.blade.frames(run.case.blade.t_at_arclength(truth.s), 1)
    pieces, _ = mesh_burrs.fin_along(F[:, :3, 3], F[:, :3, 2], F[:, :3, 0], heights,
                                     truth.width, s=truth.s)
    return pieces


def _tallest_station(run):
    """Arc length of the tallest planted flash inside the scanned stretch (mm)."""
    truth = run.case.truth[0]
    lim = (truth.s >= run.case.s[0]) & (truth.s <= run.case.s[-1])
    return float(truth.s[lim][np.argmax(truth.height[lim])])


def fork_before_after_figure(run):
    """Fig. 12: the casting with flash (a) and after the simulated removal along the path (b),
    each as a whole view and a close-up at the tallest flash, with scale bars."""
    import matplotlib.pyplot as plt
    import trimesh

    truth = run.case.truth[0]
    before = _fins(run, truth.height)
    after = _fins(run, run.residual)
    nominal = run.case.nominal
    blade = run.case.blade
    s_close = _tallest_station(run)
    zoom_cam = _close_up(blade, s_close)
    spot = blade.parting_line(blade.t_at_arclength([s_close]))
    grey = "#c4c4cc"
    renders = []
    for fins, colour in ((before, COLORS["burr"]), (after, COLORS["truth"])):
        fin_mesh = trimesh.util.concatenate(fins) if fins else None
        items = [(nominal, grey)] + ([(fin_mesh, colour)] if fin_mesh is not None else [])
        renders.append((_render(items, _FULL_VIEW, size=(420, 800), marks=spot),
                        _render(items, zoom_cam, size=(760, 800))))
    from matplotlib.patches import Patch

    fig, axes = plt.subplots(1, 4, figsize=figsize("double", 72.0),
                             gridspec_kw={"width_ratios": [42, 76, 42, 76]})
    lim = (truth.s >= run.case.s[0]) & (truth.s <= run.case.s[-1])
    h_close = float(np.interp(s_close, truth.s, truth.height))
    cusp = float(np.max(run.residual[lim]))
    titles = ["(a) before", f"(a) close-up, s = {s_close:.0f} mm: flash {format_length(h_close)}",
              "(b) after the cut", f"(b) close-up: cusps ≤ {format_length(cusp)}"]
    panels = [renders[0][0], renders[0][1], renders[1][0], renders[1][1]]
    for k, (ax, (img, ppm, pix), title) in enumerate(zip(axes, panels, titles)):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(title, fontsize=7)
        if k in (0, 2):
            scale_bar(ax, 50.0, pixels_per_mm=ppm, loc="lower left")
            ax.plot(*pix[0], "o", ms=9, mfc="none", mec="k", mew=0.7)
            ax.annotate("close-up", pix[0], xytext=(10, 0), textcoords="offset points",
                        fontsize=6.5, va="center")
        else:
            scale_bar(ax, 1.0, pixels_per_mm=ppm, loc="lower right")
    fig.legend(handles=[Patch(color=COLORS["burr"], label="flash (before)"),
                        Patch(color=COLORS["truth"], label="cusps left by the cutter (after)"),
                        Patch(color=grey, label="nominal part")],
               loc="outside lower center", ncol=3, frameon=False)
    return fig


def fork_burr_map_figure(run):
    """3D burr map: detected height along the parting line on the part, and versus truth."""
    import matplotlib.pyplot as plt
    pv = render3d.pyvista()
    from matplotlib.cm import ScalarMappable

    r = run.result
    pts, h = r.burr_map()
    top = 1.0   # mm: the colour scale (the planted flash reaches 0.9 mm)
    pv.OFF_SCREEN = True
    plotter = pv.Plotter(off_screen=True, window_size=(560, 900))
    plotter.set_background("white")
    plotter.add_mesh(_pv_mesh(run.case.nominal), color="#d0d0d8", opacity=0.35)
    line = pv.lines_from_points(pts)
    line["height_mm"] = h
    plotter.add_mesh(line.tube(radius=1.2), scalars="height_mm", cmap=burr_cmap(), clim=(0, top),
                     show_scalar_bar=False)
    _set_camera(plotter, {**_FULL_VIEW, "zoom": 1.3})
    img = plotter.screenshot(return_img=True)
    ppm = render3d.pixels_per_mm(plotter)
    plotter.close()

    fig = plt.figure(figsize=figsize("double", 95.0))
    grid = fig.add_gridspec(2, 2, width_ratios=[1, 2.2], height_ratios=[2.0, 1])
    ax0 = fig.add_subplot(grid[:, 0])
    ax1 = fig.add_subplot(grid[0, 1])
    ax2 = fig.add_subplot(grid[1, 1], sharex=ax1)
    cax = ax0.inset_axes([0.86, 0.45, 0.05, 0.4])
    ax0.imshow(img)
    ax0.set_axis_off()
    scale_bar(ax0, 50.0, pixels_per_mm=ppm, loc="lower left")
    ax0.set_title("(a) burr height on the part")
    fig.colorbar(ScalarMappable(norm=burr_norm(top), cmap=burr_cmap()), cax=cax,
                 label="burr height (mm)")
    truth = run.case.truth[0]
    ax1.plot(truth.s, truth.height, "-", color="0.3", lw=0.8, label="planted (truth)")
    ax1.plot(r.s[r.burr], r.height[r.burr], ".", ms=2, color=COLORS["burr"], label="detected")
    swept = (truth.s >= r.s[0]) & (truth.s <= r.s[-1])
    ax1.plot(truth.s[swept], run.residual[swept], "-", color=COLORS["truth"], lw=0.8,
             label="left after the cut")
    ax2.plot(r.s, 1e3 * (run.surface_distance - r.radius), "-", color=COLORS["fit"], lw=0.7)
    ax2.axhline(0.0, color="0.5", lw=0.5)
    ax2.set_ylabel("centre - r (µm)")
    ax2.set_xlabel("parting-line arc length s (mm)")
    ax2.set_title("(c) cutter centre's distance to the nominal surface, minus r")
    ax2.grid(True)
    ax1.set_xlim(r.s[0], r.s[-1])
    ax1.set_ylabel("height (mm)")
    ax1.tick_params(labelbottom=False)
    sm = run.summary()
    ax1.set_title(f"(b) {sm['found']}/{sm['planted_sections']} burr sections found; "
                  f"height error median {100 * (sm['height_rel_err_median'] or 0):.1f} %,\n"
                  f"max {100 * (sm['height_rel_err_max'] or 0):.1f} %; "
                  f"false alarms {sm['false_alarms']}/{sm['clean_sections']}")
    ax1.legend(loc="upper right", ncol=3, bbox_to_anchor=(1.0, 1.0))
    ax1.set_ylim(-0.03, 1.15)
    ax1.grid(True)
    return fig


@figure("fig11_fork_section", paper="Fig. 11", notebook="06-fork-case-study.py",
        test_params={"step": 4.0}, tolerance=4.0,
        caption="A fork cross-section (paper Fig. 11), from the seeded simulated LJ-X8080 sweep of "
                "the parametric die-cast fork blade (289 sections, 1 mm apart). (a) The CAD "
                "section (a superellipse, p = 3.5) and the laser profile; the processed window "
                "(± 4 mm round the parting line) is fitted with the CAD-chosen poly4. (b) The "
                "window: profile, RANSAC fit and the flash found as burr; below, the oriented "
                "distance f with the burr threshold ε. (c) The 6 mm cutter placed in flank mode "
                "on the fitted contour at the burr, with the cutter centres of the neighbouring "
                "sections (the trajectory) drawn in this section's plane.")
def fig11_fork_section(out=None, section=None, **params):
    """Fork cross-section: contour information, fit, burr and the cutter on the contour."""
    run = fork_run(**params)
    return [save_png(fork_section_figure(run, section), _out(out) / "fig11_fork_section.png")]


@figure("fig12_fork_before_after", paper="Fig. 12", notebook="06-fork-case-study.py",
        test_params={"step": 4.0}, tolerance=4.0,
        caption="The fork blade before and after deburring (paper Fig. 12), simulated: (a) the "
                "casting with its planted parting-line flash (0.3-0.9 mm, red), (b) after a flank "
                "cut of the 6 mm cutter along the 3D path built from the scanned sections; the "
                "cusps left between cutter passes are orange. Close-ups look across the parting "
                "line at the tallest flash (circled in the whole views), in parallel projection, "
                "so the scale bars hold everywhere in a panel; at that scale the cusps are barely "
                "visible, which is the point (their heights: fig14_fork_burr_map, panel b).")
def fig12_fork_before_after(out=None, **params):
    """Fork blade with flash, and after the simulated removal along the 3D path."""
    run = fork_run(**params)
    return [save_png(fork_before_after_figure(run), _out(out) / "fig12_fork_before_after.png")]


@figure("fig14_fork_burr_map", paper=None, notebook="06-fork-case-study.py",
        test_params={"step": 4.0}, tolerance=4.0,
        caption="The 3D burr map of the fork case: (a) the detected burr height drawn along the "
                "parting line on the part (parallel projection, scale bar; colour: burr height, "
                "the house map, light = low, dark = high), (b) detected against planted heights "
                "along the arc length, and what the simulated cut leaves, (c) the cutter centre's "
                "distance to the nominal surface minus the cutter radius: the path follows the "
                "nominal to within 2 µm.")
def fig14_fork_burr_map(out=None, **params):
    """3D burr map along the fork's parting line, and detected vs planted heights."""
    run = fork_run(**params)
    return [save_png(fork_burr_map_figure(run), _out(out) / "fig14_fork_burr_map.png")]
