"""3D scenes with PyVista, off screen: deburring regions, the sensor's laser plane, the spindle.

Builders return an unshown :class:`pyvista.Plotter` (draw more on it, or save it with
:func:`save_screenshot`, which re-encodes the pixels without metadata so reruns give
byte-identical PNGs). Everything is in part coordinates, mm.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from deburr_lab.cad.sensor import LJX8080, sensor_poses
from deburr_lab.viz.style import COLORS, OKABE_ITO

__all__ = ["pyvista", "REGION_COLOURS", "to_pyvista", "new_plotter", "add_part", "add_regions",
           "add_sensor", "add_frames", "add_spindle", "regions_plotter", "sensor_plotter",
           "spindle_plotter", "laser_fan", "save_screenshot", "parallel_camera",
           "pixels_per_mm", "world_to_pixel"]

# Region kinds in the house's colour-blind-safe colours (viz.style).
REGION_COLOURS = {"edge": OKABE_ITO["vermillion"], "parting_line": OKABE_ITO["blue"],
                  "gate": OKABE_ITO["bluish_green"]}
_PART_COLOUR = COLORS["part"]
_LASER_COLOUR = COLORS["laser"]


def pyvista():
    """The :mod:`pyvista` module, set up to render off screen without warnings.

    Every 3D view of the package imports pyvista through here: it renders off screen (no display
    is needed; VTK 9.4+ falls back to EGL/OSMesa) and VTK's logger is set to errors only, because
    VTK's X11 window otherwise prints "bad X server connection" on every off-screen render on a
    machine without a display (reports, notebooks, the explorer).
    """
    import pyvista as pv

    pv.OFF_SCREEN = True
    try:
        import vtk

        vtk.vtkLogger.SetStderrVerbosity(vtk.vtkLogger.VERBOSITY_ERROR)
    except (ImportError, AttributeError):
        pass
    return pv


def to_pyvista(mesh):
    """A trimesh as :class:`pyvista.PolyData` (triangles)."""
    pv = pyvista()
    faces = np.asarray(mesh.faces, np.int64)
    cells = np.c_[np.full(len(faces), 3), faces].ravel()
    return pv.PolyData(np.asarray(mesh.vertices, float), cells)


def new_plotter(window_size=(1000, 700), shape=(1, 1)):
    """An off-screen plotter with a white background and fixed lighting."""
    pv = pyvista()
    plotter = pv.Plotter(off_screen=True, window_size=list(window_size), shape=shape,
                         border=False, lighting="light_kit")
    plotter.set_background("white")
    return plotter


def add_part(plotter, mesh, colour=_PART_COLOUR, opacity=1.0, edges=False):
    """Draw the part; returns the actor."""
    return plotter.add_mesh(to_pyvista(mesh), color=colour, opacity=opacity, smooth_shading=False,
                            show_edges=edges, edge_color="#909090", line_width=0.5)


def add_regions(plotter, regions, radius=None, label=True):
    """Draw regions as tubes coloured by kind (:data:`REGION_COLOURS`); returns the actors."""
    pv = pyvista()
    actors = []
    seen = set()
    for region in regions:
        path = np.asarray(region.path)
        r = radius if radius is not None else max(0.004 * np.ptp(path, axis=0).max(), 0.35)
        line = pv.lines_from_points(path)
        name = {"edge": "processed edge", "parting_line": "parting line", "gate": "gate / riser"}[region.kind]
        kw = {"label": name} if label and region.kind not in seen else {}
        seen.add(region.kind)
        actors.append(plotter.add_mesh(line.tube(radius=r, n_sides=12),
                                       color=REGION_COLOURS[region.kind], **kw))
    return actors


def laser_fan(pose, sensor):
    """The laser plane inside the measuring range: a trapezoid ``(4, 3)`` in part coordinates.

    Corners (near left, near right, far right, far left): the field is ``width_near`` wide at
    ``z = +range_half`` and ``width_far`` wide at ``z = -range_half`` of the profile frame.
    """
    h = sensor.range_half
    local = np.array([[-sensor.width_near / 2, h], [sensor.width_near / 2, h],
                      [sensor.width_far / 2, -h], [-sensor.width_far / 2, -h]])
    T = np.asarray(pose, float)
    return T[:3, 3] + local[:, :1] * T[:3, 0] + local[:, 1:] * T[:3, 2]


def add_sensor(plotter, pose, sensor, points=None, head_size=(44.0, 22.0, 14.0), show_camera=True):
    """Draw the sensor head, its laser plane (measuring range) and, optionally, measured points.

    Parameters
    ----------
    pose : (4, 4) float
        Profile frame (the sensor window is at profile ``(0, standoff)``).
    sensor : deburr_lab.sensor.LaserLineSensor
    points : (K, 3) float, optional
        Measured points in part coordinates (drawn as the red laser line on the part).
    head_size : (3,) float
        Head box along the profile x, y, z axes, mm (drawn above the window).
    """
    pv = pyvista()
    T = np.asarray(pose, float)
    ex, ey, ez, o = T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3]
    fan = laser_fan(T, sensor)
    plotter.add_mesh(pv.PolyData(fan, np.array([4, 0, 1, 2, 3])), color=_LASER_COLOUR, opacity=0.25,
                     label="laser plane (measuring range)")
    # beam from the window to the top of the measuring range (outside the range: thin lines)
    window = o + sensor.standoff * ez
    for corner in fan[:2]:
        plotter.add_mesh(pv.Line(window, corner), color=_LASER_COLOUR,
                         line_width=1, opacity=0.6)
    lx, ly, lz = head_size
    centre = window + (lz / 2) * ez + (sensor.camera[0] / 2) * ex
    head = pv.Cube(center=(0, 0, 0), x_length=lx, y_length=ly, z_length=lz)
    rot = np.eye(4)
    rot[:3, 0], rot[:3, 1], rot[:3, 2], rot[:3, 3] = ex, ey, ez, centre
    plotter.add_mesh(head.transform(rot, inplace=False), color="#3a3a3a", opacity=0.55,
                     label="sensor head")
    if show_camera:
        cam = o + sensor.camera[0] * ex + sensor.camera[1] * ey + sensor.camera[2] * ez
        plotter.add_mesh(pv.Sphere(radius=2.0, center=cam), color=OKABE_ITO["orange"],
                         label="camera")
        plotter.add_mesh(pv.Line(cam, o), color=OKABE_ITO["orange"], line_width=1)
    if points is not None and len(points):
        plotter.add_mesh(pv.PolyData(np.asarray(points, float)), color=OKABE_ITO["blue"],
                         point_size=4,
                         render_points_as_spheres=True, label="measured profile")
    return plotter


def add_frames(plotter, frames, scale=4.0, every=1):
    """Draw section frames as short x (red), y (green), z (blue) axes."""
    pv = pyvista()
    frames = np.asarray(frames, float)[::every]
    for k, colour in ((0, OKABE_ITO["vermillion"]), (1, OKABE_ITO["bluish_green"]),
                      (2, OKABE_ITO["blue"])):
        lines = np.concatenate([frames[:, :3, 3], frames[:, :3, 3] + scale * frames[:, :3, k]])
        n = len(frames)
        cells = np.c_[np.full(n, 2), np.arange(n), np.arange(n) + n].ravel()
        plotter.add_mesh(pv.PolyData(lines, lines=cells), color=colour, line_width=2)
    return plotter


def add_spindle(plotter, tip, axis, cutter_radius=3.0, cutter_length=12.0, body_radius=10.0,
                body_length=45.0):
    """Draw a milling cutter (tip at ``tip``, along unit ``axis`` away from the part) and spindle."""
    pv = pyvista()
    tip = np.asarray(tip, float)
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    cutter = pv.Cylinder(center=tip + axis * cutter_length / 2, direction=axis, radius=cutter_radius,
                         height=cutter_length, resolution=32)
    collet = pv.Cylinder(center=tip + axis * (cutter_length + 4), direction=axis, radius=cutter_radius * 1.8,
                         height=8, resolution=32)
    body = pv.Cylinder(center=tip + axis * (cutter_length + 8 + body_length / 2), direction=axis,
                       radius=body_radius, height=body_length, resolution=48)
    plotter.add_mesh(cutter, color=COLORS["cutter"], label="cutter (6 mm)")
    plotter.add_mesh(collet, color="#777777")
    plotter.add_mesh(body, color="#4a6fa5", opacity=0.85, label="spindle")
    return plotter


def _view(plotter, focus, direction, up, distance):
    """Look at ``focus`` from ``direction``; parallel projection framing a ``distance / 2.2`` mm
    tall view (what the former 30-degree perspective at ``distance`` showed at the focus), so a
    scale bar holds over the whole image (:func:`pixels_per_mm`)."""
    parallel_camera(plotter, focus, direction, up, distance / 2.2)


def regions_plotter(mesh, regions, title=None, window_size=(1000, 700), view=None, plotter=None):
    """Part with its deburring regions (Fig. 2); returns the plotter.

    Parameters
    ----------
    view : (direction (3,), up (3,)), optional
        Camera direction from the part centre and view-up; default an isometric view.
    """
    p = plotter if plotter is not None else new_plotter(window_size)
    add_part(p, mesh)
    add_regions(p, regions)
    direction, up = view if view is not None else ((1.0, -1.3, 0.9), (0, 0, 1))
    _view(p, mesh.bounds.mean(0), direction, up, 1.7 * np.linalg.norm(mesh.extents))
    if title:
        p.add_text(title, font_size=11, color="black", position="upper_left")
    return p


def sensor_plotter(mesh, pose, sensor=None, points=None, regions=(), title=None, window_size=(1000, 700),
                   view=None, plotter=None):
    """Part, sensor head, laser plane and the measured line (Fig. 4); returns the plotter."""

    sensor = sensor or LJX8080
    p = plotter if plotter is not None else new_plotter(window_size)
    add_part(p, mesh)
    add_regions(p, regions, label=False)
    add_sensor(p, pose, sensor, points=points)
    T = np.asarray(pose, float)
    # Frame the sensor head, its laser plane and the lit part: their extent, plus a margin.
    head_top = T[:3, 3] + (sensor.standoff + 16.0) * T[:3, 2]
    fan = laser_fan(T, sensor)
    box = np.vstack([fan, head_top[None], head_top + 26.0 * T[:3, 0], head_top - 26.0 * T[:3, 0]])
    focus = 0.5 * (box.min(0) + box.max(0))
    direction, up = view if view is not None else (1.2 * T[:3, 1] - 0.8 * T[:3, 0] + 0.7 * T[:3, 2], T[:3, 2])
    parallel_camera(p, focus, direction, up, 1.25 * float(np.ptp(box, axis=0).max()))
    if title:
        p.add_text(title, font_size=11, color="black", position="upper_left")
    return p


def spindle_plotter(mesh, frames, index, lead, sensor=None, points=None, region=None, title=None,
                    window_size=(1000, 700), view=None, plotter=None):
    """Laser line ahead of the cutter by ``lead`` mm along the path (Fig. 10); returns the plotter.

    The cutter sits on the path at ``frames[index]`` with its axis along the frame's z (the
    sensor side); the laser plane is the frame ``lead`` mm further along the path.
    """

    sensor = sensor or LJX8080
    frames = np.asarray(frames, float)
    p = plotter if plotter is not None else new_plotter(window_size)
    add_part(p, mesh)
    if region is not None:
        add_regions(p, [region], label=True)
    s = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(frames[:, :3, 3], axis=0), axis=1))]
    ahead = int(np.clip(np.searchsorted(s, s[index] + lead), 0, len(frames) - 1))
    pose = sensor_poses(frames[ahead], sensor=sensor)
    add_sensor(p, pose, sensor, points=points, show_camera=False)
    T = frames[index]
    add_spindle(p, T[:3, 3], T[:3, 2])
    focus = 0.5 * (T[:3, 3] + frames[ahead, :3, 3]) + 20.0 * T[:3, 2]
    direction, up = view if view is not None else (T[:3, 0] * 1.4 + 0.3 * T[:3, 1] + 0.9 * T[:3, 2], T[:3, 2])
    _view(p, focus, direction, up, 235.0)
    if title:
        p.add_text(title, font_size=11, color="black", position="upper_left")
    return p, ahead


def parallel_camera(plotter, focus, direction, up, height_mm):
    """Look at ``focus`` from ``direction`` with a parallel projection ``height_mm`` tall.

    A parallel projection has one scale over the whole image, so a scale bar drawn on the
    screenshot is true everywhere (:func:`pixels_per_mm`). Returns the plotter.
    """
    direction = np.asarray(direction, float) / np.linalg.norm(direction)
    focus = np.asarray(focus, float)
    plotter.camera_position = [tuple(focus + 500.0 * direction), tuple(focus), tuple(up)]
    plotter.enable_parallel_projection()
    plotter.camera.parallel_scale = 0.5 * float(height_mm)
    # the clipping range must hold the scene, which the 500 mm stand-off alone does not ensure
    plotter.renderer.ResetCameraClippingRange()
    return plotter


def pixels_per_mm(plotter):
    """Screenshot pixels per mm of a plotter with a parallel projection (see
    :func:`parallel_camera`; ``reset_camera`` with parallel projection on also works)."""
    if not plotter.camera.parallel_projection:
        raise ValueError("pixels_per_mm needs a parallel projection (no single scale otherwise)")
    return plotter.window_size[1] / (2.0 * plotter.camera.parallel_scale)


def world_to_pixel(plotter, points):
    """``(K, 3)`` world points -> ``(K, 2)`` screenshot pixel coordinates (x right, y down)."""
    ren = plotter.renderer
    out = []
    h = plotter.window_size[1]
    for p in np.atleast_2d(np.asarray(points, float)):
        ren.SetWorldPoint(*p, 1.0)
        ren.WorldToDisplay()
        x, y, _ = ren.GetDisplayPoint()
        out.append((x, h - y))
    return np.asarray(out)


def save_screenshot(plotter, path, close=True):
    """Render ``plotter`` and write its pixels as a PNG without metadata (byte-stable); returns the path."""
    from PIL import Image

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    image = plotter.screenshot(return_img=True)
    if close:
        plotter.close()
    Image.fromarray(np.ascontiguousarray(image)).save(path, format="PNG", optimize=True)
    return path
