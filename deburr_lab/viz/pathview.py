"""Views of a robot tool path (issue 15 req. 5): the path over the part in 3D, the cutter at one
row in 3D and in its section.

The same scene as an interactive page: :func:`deburr_lab.viz.scenehtml.scene_html` of a
:func:`path_plotter` (vtk.js, offline, byte-stable); :func:`deburr_lab.inspect.toolpath.toolpath_files`
writes it as ``toolpath_scene.html`` beside the ``.vtp`` files (ParaView).

Everything takes plain arrays - a :class:`deburr_lab.robot.path.RobotPath` or anything with its
``position``, ``axis``, ``normal`` and ``kind`` - so that this module sits below ``robot`` and
``inspect`` (it imports neither). Burr points are coloured by height with the house map
(:func:`deburr_lab.viz.style.burr_cmap`), the cut in the cutter's colour, air moves grey.

- :func:`path_plotter` - an unshown off-screen pyvista plotter: part, burrs, path, optionally the
  cutter (flutes, shank, holder) at one row; :func:`deburr_lab.viz.render3d.save_screenshot`
  saves it byte-stable.
- :class:`PathExplorer` - step along a path: a slider over its rows, the pose in its section
  and in 3D (ipywidgets; headless, driven from code).
- :func:`draw_section` - matplotlib: the plane through a row normal to the travel, with the
  part's section, the burr points near it and the cutter's outline.

Examples
--------
>>> import numpy as np
>>> frame = section_frame([0.0, 0, 5], [1.0, 0, 0], [0, 0, 1.0])   # travel x, normal z
>>> (frame[:3] + 0.0).round(6).tolist()                              # u = t x w, t, w
[[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]
"""
from __future__ import annotations

import io

import numpy as np

from deburr_lab.viz import render3d
from deburr_lab.viz.style import COLORS, OKABE_ITO, burr_cmap

__all__ = ["KIND_COLOURS", "path_polydata", "add_path", "add_burr_points", "add_cutter",
           "path_plotter", "section_frame", "PathExplorer", "row_text",
           "draw_section", "travel_directions"]

#: Row kinds of a tool path drawn in colours of their role: the cut in the cutter's colour, the
#: lead arcs in sky blue, air moves (approach, retract, link) grey.
KIND_COLOURS = {"cut": COLORS["cutter"], "lead_in": OKABE_ITO["sky_blue"],
                "lead_out": OKABE_ITO["sky_blue"], "approach": "#8c8c8c", "retract": "#8c8c8c",
                "link": "#b3b3b3"}
_KINDS = tuple(KIND_COLOURS)


def _rows(path):
    position = np.asarray(path.position, dtype=float)
    kind = np.asarray(path.kind).astype(str)
    return position, kind


def path_polydata(path):
    """The path as pyvista line cells, one per move, with cell data ``kind`` (index in
    :data:`KIND_COLOURS`) - the kind of the row the move ends at."""
    pv = render3d.pyvista()
    position, kind = _rows(path)
    n = len(position)
    cells = np.column_stack([np.full(n - 1, 2), np.arange(n - 1), np.arange(1, n)]).ravel()
    poly = pv.PolyData(position, lines=cells if n > 1 else None)
    poly.cell_data["kind"] = np.array([_KINDS.index(k) if k in _KINDS else len(_KINDS) - 1
                                       for k in kind[1:]], dtype=np.int64)
    return poly


def add_path(plotter, path, line_width=3.0, axis_every=None, axis_length=4.0, label=True):
    """Draw the path's moves coloured by kind and, every ``axis_every`` cut rows, the tool axis
    as a short line (default: about 40 of them). Returns the plotter."""
    pv = render3d.pyvista()
    position, kind = _rows(path)
    poly = path_polydata(path)
    for k, colour in KIND_COLOURS.items():
        code = _KINDS.index(k)
        sel = np.flatnonzero(poly.cell_data["kind"] == code)
        if not len(sel):
            continue
        part = poly.extract_cells(sel)
        width = line_width if k in ("cut", "lead_in", "lead_out") else 0.5 * line_width
        name = {"cut": "cut", "lead_in": "lead in/out", "approach": "air moves"}.get(k)
        kw = {"label": name} if label and name else {}
        plotter.add_mesh(part, color=colour, line_width=width, **kw)
    cut = np.flatnonzero(kind == "cut")
    if len(cut):
        every = axis_every or max(len(cut) // 40, 1)
        rows = cut[::every]
        axis = np.asarray(path.axis, dtype=float)[rows]
        ends = np.vstack([position[rows], position[rows] + axis_length * axis])
        m = len(rows)
        lines = np.column_stack([np.full(m, 2), np.arange(m), np.arange(m) + m]).ravel()
        plotter.add_mesh(pv.PolyData(ends, lines=lines), color=OKABE_ITO["blue"],
                         line_width=1.0, **({"label": "tool axis"} if label else {}))
    return plotter


def add_burr_points(plotter, points, height, clim=None, point_size=5.0, scalar_bar=True):
    """Burr points coloured by height (the house burr map); returns the plotter."""
    pv = render3d.pyvista()
    points = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(points):
        return plotter
    height = np.asarray(height, dtype=float)
    top = float(np.max(height)) if height.size else 0.0
    clim = clim if clim is not None else (0.0, max(top, 0.1))
    cloud = pv.PolyData(points)
    cloud.point_data["burr height (mm)"] = height
    bar = {"title": "burr height (mm)", "color": "black", "vertical": True,
           "position_x": 0.88, "position_y": 0.12, "height": 0.6, "width": 0.05,
           "title_font_size": 14, "label_font_size": 12, "n_labels": 5, "fmt": "%.2f"}
    plotter.add_points(cloud, scalars="burr height (mm)", cmap=burr_cmap(), clim=clim,
                       point_size=point_size, render_points_as_spheres=False,
                       show_scalar_bar=scalar_bar, scalar_bar_args=bar)
    return plotter


def add_cutter(plotter, tip, axis, radius=3.0, flute_length=13.0, shank_radius=3.0,
               stick_out=30.0, holder_radius=11.0, holder_length=30.0, opacity=0.9):
    """The end mill (flutes), its shank and the holder at one pose (tip = TCP, ``axis`` from
    the tip into the spindle), as :class:`deburr_lab.robot.tool.Cutter` sizes them."""
    pv = render3d.pyvista()
    tip = np.asarray(tip, dtype=float)
    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    pieces = ((0.0, flute_length, radius, COLORS["cutter"], "cutter"),
              (flute_length, stick_out, shank_radius, "#7a5c8a", None),
              (stick_out, stick_out + holder_length, holder_radius, "#4a6fa5", "holder"))
    for z0, z1, r, colour, name in pieces:
        if z1 <= z0:
            continue
        body = pv.Cylinder(center=tip + a * 0.5 * (z0 + z1), direction=a, radius=r,
                           height=z1 - z0, resolution=48, capping=True)
        plotter.add_mesh(body, color=colour, opacity=opacity if name != "cutter" else 1.0,
                         **({"label": name} if name else {}))
    return plotter


def _bounds(*arrays):
    pts = [np.asarray(a, dtype=float).reshape(-1, 3) for a in arrays if a is not None and len(a)]
    allp = np.vstack(pts)
    return allp.min(axis=0), allp.max(axis=0)


def path_plotter(mesh=None, path=None, burr_points=None, burr_height=None, cutter=None, row=None,
                 window_size=(1000, 700), view=None, title=None, focus_on=None, legend=True):
    """Part, burrs by height, the path and (with ``row``) the cutter there; an unshown plotter.

    Parameters
    ----------
    mesh : trimesh.Trimesh, optional
        The part (reference mesh, or a height field of a golden scan).
    path : RobotPath-like, optional
    burr_points : (K, 3) float, optional
    burr_height : (K,) float, optional
    cutter : dict, optional
        :meth:`deburr_lab.robot.tool.Cutter.to_dict` sizes, for the cutter at ``row``.
    row : int, optional
        Path row to draw the cutter at.
    view : (direction, up), optional
        Camera direction from the focus and view-up (default an isometric view from +x -y +z).
    focus_on : {"all", "path", "cutter"}, optional
        What to frame (default all: mesh, path and burrs).

    Returns
    -------
    pyvista.Plotter
    """
    p = render3d.new_plotter(window_size)
    if mesh is not None:
        render3d.add_part(p, mesh, opacity=0.85)
    if burr_points is not None and len(burr_points):
        add_burr_points(p, burr_points, burr_height)
    if path is not None:
        add_path(p, path)
    tip = axis = None
    if row is not None and path is not None:
        tip = np.asarray(path.position, dtype=float)[int(row)]
        axis = np.asarray(path.axis, dtype=float)[int(row)]
        sizes = {k: v for k, v in (cutter or {}).items()
                 if k in ("radius", "flute_length", "shank_radius", "stick_out", "holder_radius",
                          "holder_length")}
        add_cutter(p, tip, axis, **sizes)
    if focus_on == "cutter" and tip is not None:
        lo, hi = tip - 25.0, tip + 25.0
    elif focus_on == "path" and path is not None:
        lo, hi = _bounds(path.position)
    else:
        lo, hi = _bounds(None if mesh is None else mesh.vertices,
                         None if path is None else path.position, burr_points)
    direction, up = view if view is not None else ((1.0, -1.3, 0.9), (0.0, 0.0, 1.0))
    span = float(np.max(hi - lo))
    render3d.parallel_camera(p, 0.5 * (lo + hi), direction, up, 1.05 * span)
    if legend and path is not None:
        p.add_legend(bcolor="white", border=True, size=(0.2, 0.2), loc="upper left",
                     face="line")
    if title:
        p.add_text(title, font_size=10, color="black", position="upper_edge")
    return p


def travel_directions(position):
    """(N, 3) unit direction of travel at each row (the move into it; the first row takes the
    next move); rows that do not move take the nearest move's."""
    p = np.asarray(position, dtype=float)
    n = len(p)
    if n < 2:
        return np.tile([1.0, 0.0, 0.0], (n, 1))
    d = np.diff(p, axis=0)
    norm = np.linalg.norm(d, axis=1)
    good = np.flatnonzero(norm > 1e-9)
    if not len(good):
        return np.tile([1.0, 0.0, 0.0], (n, 1))
    # each move takes the nearest move that has a length
    k = good[np.clip(np.searchsorted(good, np.arange(n - 1)), 0, len(good) - 1)]
    unit = d[k] / norm[k][:, None]
    return np.vstack([unit[:1], unit])


def section_frame(position, travel, normal):
    """(4, 3): the section plane's axes ``u`` (across), ``t`` (its normal, the travel), ``w``
    (the contact normal made normal to ``t``) and its origin ``position``."""
    t = np.asarray(travel, dtype=float)
    t = t / np.linalg.norm(t)
    n = np.asarray(normal, dtype=float)
    w = n - (n @ t) * t
    if np.linalg.norm(w) < 1e-9:
        seed = np.eye(3)[int(np.argmin(np.abs(t)))]
        w = seed - (seed @ t) * t
    w = w / np.linalg.norm(w)
    u = np.cross(t, w)
    return np.vstack([u, t, w, np.asarray(position, dtype=float)])


def _cutter_outline(tip, axis, radius, length, frame):
    """Outline (K, 2) of the cutter cylinder projected onto the section plane (its hull)."""
    from scipy.spatial import ConvexHull

    a = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    seed = np.eye(3)[int(np.argmin(np.abs(a)))]
    e1 = np.cross(a, seed)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(a, e1)
    phi = np.linspace(0.0, 2.0 * np.pi, 73)
    ring = radius * (np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2)
    pts = np.vstack([tip + ring, tip + length * a + ring])
    uv = np.column_stack([(pts - frame[3]) @ frame[0], (pts - frame[3]) @ frame[2]])
    try:
        hull = ConvexHull(uv)
    except Exception:            # a degenerate projection (never for a real cylinder)
        return uv
    return uv[np.append(hull.vertices, hull.vertices[0])]


def draw_section(ax, path, row, mesh=None, burr_points=None, burr_height=None, radius=3.0,
                 flute_length=13.0, half_width=12.0, slab=0.5):
    """The pose of row ``row`` in its section: the plane through the TCP normal to the travel.

    Draws the part's section (``mesh``), the burr points within ``slab`` mm of the plane
    (coloured by height), the cutter (flutes) projected onto the plane, its axis, the TCP and
    the contact normal. Axes: ``u`` across the travel, ``w`` along the contact normal, mm from
    the TCP. Returns ``ax``.
    """
    position = np.asarray(path.position, dtype=float)
    kind = np.asarray(path.kind).astype(str)
    row = int(row)
    t = travel_directions(position)[row]
    normal = np.asarray(path.normal, dtype=float)[row]
    axis = np.asarray(path.axis, dtype=float)[row]
    frame = section_frame(position[row], t, normal)
    o = frame[3]
    if mesh is not None:
        import trimesh

        segs = trimesh.intersections.mesh_plane(mesh, frame[1], o)
        if len(segs):
            uv = np.stack([(segs - o) @ frame[0], (segs - o) @ frame[2]], axis=-1)
            keep = np.all(np.abs(uv) < 4 * half_width, axis=(1, 2))
            for k, seg in enumerate(uv[keep]):
                ax.plot(seg[:, 0], seg[:, 1], "-", color=COLORS["fit"], lw=1.0,
                        label="part section" if k == 0 else None)
    if burr_points is not None and len(burr_points):
        bp = np.asarray(burr_points, dtype=float)
        d = (bp - o) @ frame[1]
        near = np.abs(d) < slab
        if near.any():
            uv = np.column_stack([(bp[near] - o) @ frame[0], (bp[near] - o) @ frame[2]])
            h = np.asarray(burr_height, dtype=float)[near] if burr_height is not None else None
            top = float(np.max(burr_height)) if burr_height is not None and len(burr_height) else 0.1
            ax.scatter(uv[:, 0], uv[:, 1], c=h, cmap=burr_cmap(), vmin=0.0, vmax=max(top, 0.1),
                       s=4, lw=0, label="burr points", zorder=3)
    outline = _cutter_outline(position[row], axis, radius, flute_length, frame)
    ax.fill(outline[:, 0], outline[:, 1], color=COLORS["cutter"], alpha=0.25, lw=0)
    ax.plot(outline[:, 0], outline[:, 1], "-", color=COLORS["cutter"], lw=0.8,
            label="cutter (projected)")
    a2 = np.array([axis @ frame[0], axis @ frame[2]])
    ax.plot([0.0, 6.0 * a2[0]], [0.0, 6.0 * a2[1]], "--", color=COLORS["cutter"], lw=0.8)
    n2 = np.array([normal @ frame[0], normal @ frame[2]])
    ax.annotate("", xy=(3.0 * n2[0], 3.0 * n2[1]), xytext=(0.0, 0.0),
                arrowprops={"arrowstyle": "->", "color": COLORS["fit2"], "lw": 0.8})
    ax.plot([0.0], [0.0], "o", color="black", ms=2.5, label="TCP")
    ax.set_xlim(-half_width, half_width)
    ax.set_ylim(-half_width, half_width)
    ax.set_aspect("equal")
    ax.set_xlabel("across the travel (mm)")
    ax.set_ylabel("along the contact normal (mm)")
    ax.set_title(f"row {row}: {kind[row]}, axis out of plane {np.degrees(np.arcsin(min(abs(axis @ frame[1]), 1.0))):.0f}°")
    return ax


def row_text(path, row):
    """One path row as ``{column: value}`` (what ``toolpath.csv`` holds for it)."""
    row = int(row)
    p, a, n = (np.asarray(getattr(path, k), dtype=float)[row] for k in ("position", "axis",
                                                                       "normal"))
    out = {"row": row, "x": p[0], "y": p[1], "z": p[2], "i": a[0], "j": a[1], "k": a[2],
           "nx": n[0], "ny": n[1], "nz": n[2]}
    for key, attr in (("feed_mm_s", "feed"), ("burr_id", "burr_id"), ("pass", "pass_no"),
                      ("s_mm", "s"), ("kind", "kind")):
        if hasattr(path, attr):
            v = np.asarray(getattr(path, attr))[row]
            out[key] = v.item() if hasattr(v, "item") else v
    return out


class PathExplorer:
    """Step along a tool path: a slider over its rows, the pose in its section and in 3D.

    Plain ipywidgets (``widgets["row"]`` an ``IntSlider``, ``widgets["figure"]`` an ``Image``)
    around one static matplotlib figure - left the row's section (:func:`draw_section`), right
    the 3D scene with the cutter, shank and holder at the row (:func:`path_plotter`, off screen)
    - so it runs headless and is driven from code (``ex.widgets["row"].value = 120``) as
    :class:`deburr_lab.viz.explorer.ScanExplorer` is.

    Parameters
    ----------
    path : RobotPath-like
        ``position``, ``axis``, ``normal`` (N, 3) and ``kind`` (N,).
    mesh : trimesh.Trimesh, optional
        The part (its section is drawn; the 3D view shows it).
    burr_points : (K, 3) float, optional
    burr_height : (K,) float, optional
    cutter : dict, optional
        :meth:`deburr_lab.robot.tool.Cutter.to_dict` sizes (default the 6 mm end mill).
    with_3d : bool
        Render the 3D view too (a pyvista screenshot per row; False: the section only).
    """

    def __init__(self, path, mesh=None, burr_points=None, burr_height=None, cutter=None,
                 with_3d=True, figsize=(11.0, 4.8), dpi=80, window_size=(560, 480)):
        import ipywidgets as w
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        self.path, self.mesh = path, mesh
        self.burr_points, self.burr_height = burr_points, burr_height
        self.cutter = dict(cutter or {})
        self.with_3d, self.dpi, self.window_size = bool(with_3d), dpi, tuple(window_size)
        n = len(np.asarray(path.position))
        if n == 0:
            raise ValueError("the path has no rows")
        kind = np.asarray(path.kind).astype(str)
        cut = np.flatnonzero(kind == "cut")
        first = int(cut[0]) if len(cut) else 0
        self._figure = Figure(figsize=figsize)
        FigureCanvasAgg(self._figure)
        self.widgets = {
            "row": w.IntSlider(value=first, min=0, max=n - 1, description="path row",
                               continuous_update=False, layout=w.Layout(width="95%")),
            "next_cut": w.Button(description="next burr"),
            "info": w.HTML(),
            "figure": w.Image(format="png"),
        }
        self.widgets["row"].observe(lambda change: self.update(), names="value")
        self.widgets["next_cut"].on_click(lambda _: self.next_burr())
        self.ui = w.VBox([w.HBox([self.widgets["row"], self.widgets["next_cut"]]),
                          self.widgets["info"], self.widgets["figure"]])
        self.update()

    @property
    def row(self):
        return int(self.widgets["row"].value)

    def next_burr(self):
        """Jump to the first cut row of the next burr (wraps round)."""
        bid = np.asarray(getattr(self.path, "burr_id", np.zeros(len(self.path.position))))
        kind = np.asarray(self.path.kind).astype(str)
        cut = np.flatnonzero(kind == "cut")
        starts = cut[np.r_[True, bid[cut][1:] != bid[cut][:-1]]] if len(cut) else cut
        later = starts[starts > self.row]
        if len(starts):
            self.widgets["row"].value = int(later[0] if len(later) else starts[0])

    def render_png(self):
        """The figure of the current row as PNG bytes."""
        from deburr_lab.viz.style import house_style

        fig = self._figure
        fig.clear()
        with house_style():
            if self.with_3d:
                ax, ax3 = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.0, 1.1]})
                p = path_plotter(self.mesh, self.path, self.burr_points, self.burr_height,
                                 cutter=self.cutter, row=self.row, focus_on="cutter",
                                 window_size=self.window_size, legend=False)
                try:
                    img = p.screenshot(return_img=True)
                finally:
                    p.close()
                ax3.imshow(img)
                ax3.set_axis_off()
                ax3.set_title("3D: the cutter, shank and holder at this row")
            else:
                ax = fig.subplots(1, 1)
            sizes = {k: self.cutter[k] for k in ("radius", "flute_length") if k in self.cutter}
            draw_section(ax, self.path, self.row, self.mesh, self.burr_points, self.burr_height,
                         **sizes)
            fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=self.dpi, metadata={"Software": None})
        return buf.getvalue()

    def update(self):
        """Redraw for the slider's row."""
        info = row_text(self.path, self.row)
        cells = " · ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                           for k, v in info.items())
        self.widgets["info"].value = f"<code>{cells}</code>"
        self.widgets["figure"].value = self.render_png()

    def _ipython_display_(self):
        from IPython.display import display

        display(self.ui)
