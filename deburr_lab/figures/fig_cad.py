"""CAD stage figures: deburring regions (Fig. 2), the sensor and its laser plane (Fig. 4), and the
laser line ahead of the spindle (Fig. 10).

3D panels are rendered off screen with pyvista (:mod:`deburr_lab.render3d`) and placed in a
matplotlib figure, so :func:`deburr_lab.figures.save_png` writes byte-stable files. The real
machined part is ``data/cad/featuretype.STL`` (inch, converted to mm at load); gates and parting
lines are shown on :func:`deburr_lab.sections.simple_casting`, a cast-like bar built in code.
"""
from dataclasses import replace
from pathlib import Path

import numpy as np

from deburr_lab.cad.regions import gate_region, parting_line, sharp_edges
from deburr_lab.cad.sections import cut_sections, section_frames
from deburr_lab.cad.sensor import LJX8080, scan_mesh, sensor_poses
from deburr_lab.figures import figure, save_png
from deburr_lab.io.mesh import load_mesh
from deburr_lab.paths import data_file, figures_dir
from deburr_lab.sim.castings import simple_casting
from deburr_lab.viz import render3d
from deburr_lab.viz.style import COLORS, category_colors, figsize, scale_bar

__all__ = ["fig02_regions", "fig04_sensor", "fig10_spindle", "fig21_cad_sections", "machined_part",
           "casting_regions"]

SEED = 2022
_PANEL = (900, 700)


def _out(out):

    return figures_dir() if out is None else Path(out)


def _image(plotter):
    """Screenshot and scale (pixels per mm; the renders use a parallel projection)."""
    image = plotter.screenshot(return_img=True)
    ppm = render3d.pixels_per_mm(plotter)
    plotter.close()
    return np.asarray(image), ppm


def machined_part(name="featuretype.STL", angle_deg=60.0, min_length=8.0):
    """The bundled machined part and its processed (sharp) edges on the top side.

    Returns
    -------
    mesh : trimesh.Trimesh
    edges : list of Region
        Sharp-edge chains at least ``min_length`` mm long whose sensor side points upwards
        (``up_z > 0``): the edges a sensor above the part can scan.
    """

    mesh = load_mesh(data_file("cad", name))
    edges = [r for r in sharp_edges(mesh, angle_deg=angle_deg, min_length=min_length)
             if np.mean(r.up[:, 2]) > 0.2]
    return mesh, edges


def casting_regions(step=2.5):
    """The cast-like bar, its parting line (plane z = 0) and a bow over its gate stub."""

    part = simple_casting(length=80.0, width=36.0, height=24.0, gate_radius=6.0, gate_height=8.0)
    line = parting_line(part, *part.metadata["parting_plane"])
    (gx, gy, gz), radius = part.metadata["gate"]
    t = np.linspace(0.0, 2 * np.pi, 65)
    outline = np.c_[gx + radius * np.cos(t), gy + radius * np.sin(t), np.full_like(t, gz + 0.5)]
    gate = gate_region(outline=outline, step=step, direction=(1.0, 0.0, 0.0))
    return part, line, gate


@figure("fig02_regions", tolerance=4.0, paper="Fig. 2", notebook="01-cad-sections.py",
        caption="Deburring regions on CAD models (paper Fig. 2): (a) processed edges of a machined "
                "part, the sharp-edge chains (dihedral angle above 60°) of the bundled "
                "featuretype.STL; (b) the parting line of a cast-like bar built in code, the mesh "
                "cut by its parting plane; (c) a bow-shaped loop of passes over its gate stub. "
                "Colours: processed edges vermillion, parting line blue, gate passes green. "
                "Parallel projections, so the scale bars hold over each panel.")
def fig02_regions(out=None, **params):
    """Deburring regions on CAD models: (a) processed edges of a machined part (sharp-edge chains
    from dihedral angles), (b) the parting line of a casting (mesh x parting plane), (c) a
    bow-shaped loop over a gate."""
    import matplotlib.pyplot as plt


    mesh, edges = machined_part(**{k: params[k] for k in ("angle_deg", "min_length") if k in params})
    part, line, gate = casting_regions()
    images = [
        _image(render3d.regions_plotter(mesh, edges, window_size=_PANEL, view=((1.0, -1.4, 1.3), (0, 0, 1)))),
        _image(render3d.regions_plotter(part, [line], window_size=_PANEL, view=((0.8, -1.2, 0.9), (0, 0, 1)))),
        _image(render3d.regions_plotter(part, [gate], window_size=_PANEL, view=((0.6, -1.0, 1.4), (0, 0, 1)))),
    ]
    titles = [f"(a) processed edges: {len(edges)} sharp-edge chains",
              f"(b) parting line: a {line.length:.0f} mm loop",
              f"(c) gate / riser: {len(gate.path) // 2} passes, {gate.length:.0f} mm"]
    fig, axes = plt.subplots(1, 3, figsize=figsize("double", 52.0))
    for ax, (image, ppm), title in zip(axes, images, titles):
        ax.imshow(image)
        ax.set_title(title)
        ax.set_axis_off()
        scale_bar(ax, pixels_per_mm=ppm, loc="lower left")
    return [save_png(fig, _out(out) / "fig02_regions.png")]


def _scene_profile(mesh, region, fraction, sensor, rng, step=0.5):

    frames = section_frames(region, step)
    k = int(round(fraction * (len(frames) - 1)))
    pose = sensor_poses(frames[k], sensor=sensor)
    result = scan_mesh(mesh, pose[None], sensor=sensor, rng=rng)
    section = cut_sections(mesh, frames[k][None], half_width=sensor.width_far / 2 + 2)[0]
    return pose, result, section


@figure("fig04_sensor", tolerance=4.0, paper="Fig. 4", notebook="01-cad-sections.py",
        caption="The burr detection system (paper Fig. 4), simulated: the laser line sensor "
                "(LJ-X8080 preset: 3,200 points, 41 ± 20.5 mm measuring range, 30-39 mm field), "
                "its laser plane inside the measuring range, the camera (orange) and the lit "
                "profile (blue) on (a) a pocket rim of featuretype.STL, a processed edge, and (b) "
                "the parting line of the cast bar. Below, each simulated profile in the sensor's "
                "frame against the CAD section; dropouts by cause (camera shadow, steep faces, "
                "out of range, missed). Top row: parallel projections with scale bars.")
def fig04_sensor(out=None, **params):
    """Burr detection system: the laser line sensor (LJ-X8080 preset), its laser plane and the part,
    scanning (a) a processed edge and (b) a parting line; below, the simulated profiles in the
    sensor's frame against the CAD section (dropouts: camera shadow, steep faces)."""
    import matplotlib.pyplot as plt


    sensor = replace(LJX8080, noise=params.get("noise", 0.005), spike_rate=params.get("spike_rate", 0.001))
    mesh, edges = machined_part()
    part, line, _ = casting_regions()
    # (a) a pocket rim of featuretype: the camera, offset along +x, cannot see the faces beyond
    # the rim on the -x side (shadow dropouts); (b) a long side of the casting's parting line.
    cases = [("(a) processed edge", mesh, edges[6], 0.8), ("(b) parting line", part, line, 0.3)]
    fig, axes = plt.subplots(2, 2, figsize=figsize("double", 150.0),
                             gridspec_kw={"height_ratios": [1.0, 1.0]})
    for col, (title, m, region, fraction) in enumerate(cases):
        pose, result, section = _scene_profile(m, region, fraction, sensor, SEED + col)
        p = render3d.sensor_plotter(m, pose, sensor, points=result.points_3d(0), regions=[region],
                                    window_size=(900, 800))
        image, ppm = _image(p)
        axes[0, col].imshow(image)
        axes[0, col].set_axis_off()
        axes[0, col].set_title(f"{title}: sensor, laser plane and part")
        scale_bar(axes[0, col], 10.0, pixels_per_mm=ppm, loc="lower left")
        ax = axes[1, col]
        for k, poly in enumerate(section.polylines):
            ax.plot(poly[:, 0], poly[:, 1], color="0.45", lw=0.8,
                    label="CAD section" if k == 0 else None)
        scan = result.scan
        v = scan.valid[0]
        ax.plot(scan.x[0, v], scan.z[0, v], ".", ms=0.8, color=COLORS["fit"],
                label="simulated profile")
        counts = result.dropout_counts()
        lost = ", ".join(f"{k} {n}" for k, n in counts.items() if k != "valid" and n)
        h = sensor.range_half
        ax.plot([-sensor.width_near / 2, sensor.width_near / 2, sensor.width_far / 2, -sensor.width_far / 2,
                 -sensor.width_near / 2], [h, h, -h, -h, h], ":", color=COLORS["laser"], lw=0.8,
                label="measuring range")
        ax.set_aspect("equal")
        ax.set_xlabel("x across the laser line (mm)")
        ax.set_ylabel("z towards the sensor (mm)")
        ax.set_title(f"({'cd'[col]}) simulated profile: {v.sum():,} of {v.size:,} points\n"
                     f"dropouts: {lost or 'none'}")
        ax.grid(True)
    fig.legend(*axes[1, 0].get_legend_handles_labels(), loc="outside lower center", ncol=3,
               frameon=False, markerscale=3)
    return [save_png(fig, _out(out) / "fig04_sensor.png")]


@figure("fig10_spindle", tolerance=4.0, paper="Fig. 10", notebook="01-cad-sections.py",
        caption="Relative position of the scan line and the spindle (paper Fig. 10), simulated on "
                "the cast bar: the laser plane (blue) runs 20 mm ahead of the 6 mm cutter "
                "(purple) along the parting line, so each section is measured before the cutter "
                "reaches it. Parallel projection with a scale bar.")
def fig10_spindle(out=None, lead=20.0, **params):
    """Relative position of the scan line and the spindle: the laser plane runs ``lead`` mm ahead
    of the 6 mm cutter along the parting line, so each section is measured before the cutter
    reaches it."""
    import matplotlib.pyplot as plt


    sensor = replace(LJX8080, noise=0.005)
    part, line, _ = casting_regions()
    frames = section_frames(line, 1.0)
    # the cutter on the middle of a long side, travelling towards +x
    start = np.asarray(params.get("cutter_at", (-12.0, 18.0, 0.0)), float)
    index = int(np.argmin(np.linalg.norm(frames[:, :3, 3] - start, axis=1)))
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(frames[:, :3, 3], axis=0), axis=1))]
    ahead = int(np.clip(np.searchsorted(s, s[index] + lead), 0, len(frames) - 1))
    result = scan_mesh(part, sensor_poses(frames[ahead], sensor=sensor)[None], sensor=sensor, rng=SEED)
    T = frames[index]
    # from above and a little behind, outward (the tool axis) pointing up in the image
    view = (np.array([0.0, 0.0, 1.0]) + 0.35 * T[:3, 2] - 0.35 * T[:3, 1], T[:3, 2])
    plotter, _ = render3d.spindle_plotter(part, frames, index, lead, sensor, region=line,
                                          points=result.points_3d(0), window_size=(1100, 750),
                                          view=view)
    image, ppm = _image(plotter)
    fig, ax = plt.subplots(figsize=figsize("single", 62.0))
    ax.imshow(image)
    ax.set_axis_off()
    scale_bar(ax, 20.0, pixels_per_mm=ppm, loc="lower left")
    gap = np.linalg.norm(frames[ahead, :3, 3] - frames[index, :3, 3])
    ax.set_title(f"laser plane {lead:g} mm ahead of the cutter along the path\n"
                 f"(chord {gap:.1f} mm)", fontsize=7)
    return [save_png(fig, _out(out) / "fig10_spindle.png")]


@figure("fig21_cad_sections", paper=None, notebook="01-cad-sections.py",
        caption="CAD sections along deburring regions, every 0.5 mm, each in its plane's local "
                "(x, z) frame with z towards the sensor, split into segments (colours) at corners "
                "and line/arc changes for model selection (paper Sec. 2.1, step 2): (a) across a "
                "processed edge of featuretype.STL, (b) across the cast bar's parting line, (c) "
                "across a gate pass. Ticks mark segment ends; the cross is the path point.")
def fig21_cad_sections(out=None, step=0.5, **params):
    """CAD sections along deburring regions, in each plane's local (x, z) frame, split into
    segments for model selection (paper Sec. 2.1 step 2): (a) across a processed edge of
    featuretype.STL, (b) across the casting's parting line, (c) across a gate pass."""
    import matplotlib.pyplot as plt


    mesh, edges = machined_part()
    part, line, gate = casting_regions()
    cases = [("(a) processed edge", mesh, edges[0], 0.2, 12.0), ("(b) parting line", part, line, 0.3, 20.0),
             ("(c) gate pass", part, gate, 0.1, 12.0)]
    fig, axes = plt.subplots(1, 3, figsize=figsize("double", 66.0))
    colours = category_colors(8)
    for ax, (title, m, region, fraction, half) in zip(axes, cases):
        frames = section_frames(region, step)
        k = int(round(fraction * (len(frames) - 1)))
        section = cut_sections(m, frames[k][None], half_width=half)[0]
        for j in range(len(section.segments)):
            pts = section.segment_points(j)
            ax.plot(pts[:, 0], pts[:, 1], "-", lw=1.2, color=colours[j % len(colours)])
            ax.plot(pts[[0, -1], 0], pts[[0, -1], 1], "k|", ms=5, mew=0.6)
        ax.plot([0], [0], "k+", ms=7, mew=0.8)
        ax.annotate("path point", (0, 0), (4, 4), textcoords="offset points", fontsize=6.5)
        ax.annotate("", (0, 0.3 * half), (0, 0), arrowprops=dict(arrowstyle="->", lw=0.8,
                    color="0.3"))
        ax.text(0.02 * half, 0.32 * half, "sensor side (+z)", fontsize=6.5, color="0.3")
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_aspect("equal")
        ax.grid(True)
        ax.set_xlabel("local x (mm)")
        ax.set_ylabel("local z (mm)")
        state = "closed" if section.closed else "open"
        ax.set_title(f"{title}: section {k} of {len(frames)}\n{len(section.segments)} segments, "
                     f"{len(section.points)} points, {state}")
    return [save_png(fig, _out(out) / "fig21_cad_sections.png")]
