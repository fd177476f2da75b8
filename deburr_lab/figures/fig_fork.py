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
    """Fig. 11: (a) the CAD cross-section with the scanned window, (b) scan, fit and burr,
    (c) the cutter placed on the fitted contour at the burr."""
    import matplotlib.pyplot as plt


    k = _pick_section(run, section)
    case, r = run.case, run.result
    res = r.results[k]
    prm = case.section_params()[k]
    x, z, valid = run.x[k], run.z[k], run.valid[k]
    lo, hi = -4.0, 4.0
    win = valid & (x >= lo) & (x <= hi)
    fig, axes = plt.subplots(1, 3, figsize=(13.5, 4.4), gridspec_kw={"width_ratios": [1, 1.4, 1.4]})

    ax = axes[0]
    ring = superellipse_ring(prm["a"], prm["b"], prm["p"], 512)
    ax.fill(ring[:, 0] + prm["xc"], ring[:, 1] + prm["zc"], color="0.85", ec="0.3", lw=1.0,
            label="CAD section")
    ax.plot(x[valid], z[valid], ".", ms=1.0, color="tab:blue", label="laser profile")
    ax.axvspan(lo, hi, color="tab:orange", alpha=0.15, label="processed window")
    ax.annotate("parting line\n(u = a)", (0, 0), (-3.5, -7), arrowprops=dict(arrowstyle="->"),
                fontsize=8)
    ax.set_aspect("equal")
    ax.set_title(f"(a) section {k}, s = {case.s[k]:.0f} mm", fontsize=10)
    ax.set_xlabel("x across the parting line (mm)")
    ax.set_ylabel("z towards the sensor (mm)")
    ax.legend(fontsize=7, loc="lower center", framealpha=0.9)

    ax = axes[1]
    burr = res.burrs.mask[win]
    pts_x, pts_z = x[win], z[win]
    ax.plot(pts_x[~burr], pts_z[~burr], ".", ms=2, color="tab:blue", label="profile (nominal)")
    ax.plot(pts_x[burr], pts_z[burr], ".", ms=2.5, color="tab:red", label="burr points")
    fit = res.model.evaluate((lo, hi), n=400)
    ax.plot(fit[:, 0], fit[:, 1], "-", color="k", lw=1.0, label=f"RANSAC {res.model_name}")
    ax.plot(fit[:, 0], fit[:, 1] + res.burrs.eps, ":", color="0.4", lw=0.8,
            label=f"eps = {1e3 * res.burrs.eps:.0f} um")
    ax.set_xlim(-2.5, 2.5)
    ax.set_ylim(-0.4, 1.2)
    ax.set_title(f"(b) contour information: burr {r.height[k]:.3f} mm "
                 f"(planted {run.true_height[k]:.3f})", fontsize=10)
    ax.set_xlabel("x (mm)")
    ax.legend(fontsize=7, loc="upper left")

    ax = axes[2]
    ax.plot(pts_x, pts_z, ".", ms=1.5, color="tab:blue")
    ax.plot(fit[:, 0], fit[:, 1], "-", color="k", lw=1.0)
    c = r.centre_local[k]
    n = r.normal_local[k]
    foot = c - r.radius * n
    circle = plt.Circle(c, r.radius, fill=False, ec="tab:red", lw=1.5, label="cutter (flank, r = 3 mm)")
    ax.add_patch(circle)
    ax.plot(*c, "+", color="tab:red", ms=10)
    ax.annotate("", c, foot, arrowprops=dict(arrowstyle="<-", color="tab:red"))
    # the cutter trajectory: neighbouring sections' centres, drawn in this section's plane
    ax.plot(r.centre_local[max(0, k - 20):k + 21, 0], r.centre_local[max(0, k - 20):k + 21, 1],
            ".", ms=2, color="tab:purple", label="centres, sections k-20..k+20")
    ax.set_aspect("equal")
    ax.set_xlim(-5, 5)
    ax.set_ylim(-1.5, 7.0)
    ax.set_title(f"(c) cutter trajectory: centre {run.surface_distance[k]:.4f} mm from the surface",
                 fontsize=10)
    ax.set_xlabel("x (mm)")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return fig


def _pv_mesh(mesh):
    import pyvista as pv

    faces = np.column_stack([np.full(len(mesh.faces), 3), mesh.faces]).ravel()
    return pv.PolyData(np.asarray(mesh.vertices, dtype=float), faces)


def _render(meshes, camera, size=(900, 700)):
    """Render ``[(trimesh, colour), ...]`` off screen; returns an RGB image array.

    ``camera`` is ``{"view": (3,), "up": (3,)}`` (whole scene, looking along -view) or
    ``{"focus": (3,), "position": (3,), "up": (3,)}`` (a close-up).
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    plotter = pv.Plotter(off_screen=True, window_size=size)
    plotter.set_background("white")
    for mesh, colour in meshes:
        plotter.add_mesh(_pv_mesh(mesh), color=colour, smooth_shading=True)
    _set_camera(plotter, camera)
    img = plotter.screenshot(return_img=True)
    plotter.close()
    return img


def _set_camera(plotter, camera):
    if "view" in camera:
        plotter.view_vector(camera["view"], viewup=camera["up"])
        plotter.reset_camera()
        plotter.camera.zoom(camera.get("zoom", 1.0))
    else:
        plotter.camera_position = [tuple(camera["position"]), tuple(camera["focus"]),
                                   tuple(camera["up"])]
        plotter.camera.view_angle = camera.get("view_angle", 30.0)


# Whole fork seen from the scanned (+X) side, crown up; close-up on the end of the flash.
_FULL_VIEW = {"view": (1.0, 0.35, 0.0), "up": (0.0, 0.0, -1.0), "zoom": 1.7}


def _close_up(blade, s):
    p = blade.parting_line(blade.t_at_arclength([s]))[0]
    return {"focus": p, "position": p + np.array([44.0, 28.0, -12.0]), "up": (0.0, 0.0, -1.0),
            "view_angle": 30.0}


def _fins(run, heights):
    """Fin bodies of the scanned side rebuilt with ``heights`` at the truth stations."""

    truth = run.case.truth[0]
    F = run.case.blade.frames(run.case.blade.t_at_arclength(truth.s), 1)
    pieces, _ = mesh_burrs.fin_along(F[:, :3, 3], F[:, :3, 2], F[:, :3, 0], heights,
                                     truth.width, s=truth.s)
    return pieces


def fork_before_after_figure(run):
    """Fig. 12: the casting with flash (a) and after the simulated removal along the path (b)."""
    import matplotlib.pyplot as plt
    import trimesh

    truth = run.case.truth[0]
    before = _fins(run, truth.height)
    after = _fins(run, run.residual)
    nominal = run.case.nominal
    blade = run.case.blade
    total = blade.arclength([1.0])[0]
    zoom_cam = _close_up(blade, 0.40 * total)      # the flash ends here (the clean stretch starts)
    grey = "#c4c4cc"
    imgs = []
    for fins, colour in ((before, "#d62728"), (after, "#ff7f0e")):
        fin_mesh = trimesh.util.concatenate(fins) if fins else None
        items = [(nominal, grey)] + ([(fin_mesh, colour)] if fin_mesh is not None else [])
        imgs.append((_render(items, _FULL_VIEW, size=(420, 800)),
                     _render(items, zoom_cam, size=(620, 800))))
    fig, axes = plt.subplots(1, 4, figsize=(14, 6.4), gridspec_kw={"width_ratios": [42, 62, 42, 62]})
    titles = ["(a) before: flash (red)", "(a) close-up: end of the flash at s = 40 %",
              "(b) after: residual cusps (orange)", "(b) close-up"]
    for ax, img, title in zip(axes, [imgs[0][0], imgs[0][1], imgs[1][0], imgs[1][1]], titles):
        ax.imshow(img)
        ax.set_axis_off()
        ax.set_title(title, fontsize=10)
    lim = (truth.s >= run.case.s[0]) & (truth.s <= run.case.s[-1])
    fig.suptitle(f"Fork blade casting: flash up to {truth.height[lim].max():.2f} mm before; after the "
                 f"simulated flank cut along the 3D path (r = {run.result.radius:g} mm) the cusps "
                 f"left are <= {run.residual[lim].max() * 1e3:.0f} um", fontsize=11)
    fig.tight_layout()
    return fig


def fork_burr_map_figure(run):
    """3D burr map: detected height along the parting line on the part, and versus truth."""
    import matplotlib.pyplot as plt
    import pyvista as pv

    r = run.result
    pts, h = r.burr_map()
    pv.OFF_SCREEN = True
    plotter = pv.Plotter(off_screen=True, window_size=(560, 900))
    plotter.set_background("white")
    plotter.add_mesh(_pv_mesh(run.case.nominal), color="#d0d0d8", opacity=0.35)
    line = pv.lines_from_points(pts)
    line["height_mm"] = h
    plotter.add_mesh(line.tube(radius=1.2), scalars="height_mm", cmap="inferno", clim=(0, 1.0),
                     scalar_bar_args={"title": "burr height (mm)", "color": "black",
                                      "vertical": True, "position_x": 0.82, "position_y": 0.2})
    _set_camera(plotter, {**_FULL_VIEW, "zoom": 1.3})
    img = plotter.screenshot(return_img=True)
    plotter.close()

    fig = plt.figure(figsize=(13, 6.4))
    grid = fig.add_gridspec(2, 2, width_ratios=[1, 1.7], height_ratios=[2.2, 1])
    ax0 = fig.add_subplot(grid[:, 0])
    ax1 = fig.add_subplot(grid[0, 1])
    ax2 = fig.add_subplot(grid[1, 1], sharex=ax1)
    ax0.imshow(img)
    ax0.set_axis_off()
    ax0.set_title("(a) detected burr height along the parting line", fontsize=10)
    truth = run.case.truth[0]
    ax1.plot(truth.s, truth.height, "-", color="0.3", lw=1.0, label="planted (truth)")
    ax1.plot(r.s[r.burr], r.height[r.burr], ".", ms=3, color="tab:red", label="detected")
    swept = (truth.s >= r.s[0]) & (truth.s <= r.s[-1])
    ax1.plot(truth.s[swept], run.residual[swept], "-", color="tab:orange", lw=1.0,
             label="left after the cut")
    ax2.plot(r.s, 1e3 * (run.surface_distance - r.radius), "-", color="tab:blue", lw=0.8)
    ax2.axhline(0.0, color="0.5", lw=0.5)
    ax2.set_ylabel("centre - r (um)")
    ax2.set_xlabel("parting-line arc length s (mm)")
    ax2.set_title("(c) cutter centre distance to the nominal surface minus r", fontsize=9)
    ax2.grid(alpha=0.3)
    ax1.set_xlim(r.s[0], r.s[-1])
    ax1.set_ylabel("height (mm)")
    sm = run.summary()
    ax1.set_title(f"(b) {sm['found']}/{sm['planted_sections']} burr sections found, "
                  f"height error median {100 * (sm['height_rel_err_median'] or 0):.1f} %, "
                  f"max {100 * (sm['height_rel_err_max'] or 0):.1f} %; "
                  f"false alarms {sm['false_alarms']}/{sm['clean_sections']}", fontsize=9)
    ax1.legend(fontsize=8, loc="upper right", ncol=3)
    ax1.set_ylim(-0.03, 1.1)
    ax1.grid(alpha=0.3)
    fig.tight_layout()
    return fig


@figure("fig11_fork_section", paper="Fig. 11", notebook="06-fork-case-study.py")
def fig11_fork_section(out=None, section=None, **params):
    """Fork cross-section: contour information, fit, burr and the cutter on the contour."""
    run = fork_run(**params)
    return [save_png(fork_section_figure(run, section), _out(out) / "fig11_fork_section.png")]


@figure("fig12_fork_before_after", paper="Fig. 12", notebook="06-fork-case-study.py")
def fig12_fork_before_after(out=None, **params):
    """Fork blade with flash, and after the simulated removal along the 3D path."""
    run = fork_run(**params)
    return [save_png(fork_before_after_figure(run), _out(out) / "fig12_fork_before_after.png")]


@figure("fig14_fork_burr_map", paper=None, notebook="06-fork-case-study.py")
def fig14_fork_burr_map(out=None, **params):
    """3D burr map along the fork's parting line, and detected vs planted heights."""
    run = fork_run(**params)
    return [save_png(fork_burr_map_figure(run), _out(out) / "fig14_fork_burr_map.png")]
