"""Burrs in 3D -> a robot tool path: placement (Fig. 7) and the modifiers, chained.

:func:`build_toolpath` takes :class:`~deburr_lab.robot.path.BurrSpan` s and returns a
:class:`~deburr_lab.robot.path.RobotPath`:

1. contacts uniformly spaced (``step``), burrs ordered along the part's edges (``order``);
2. tool axes of the placement (:class:`~deburr_lab.robot.tool.Cutter`), smoothed to at most
   ``max_tilt_rate`` deg per mm of contact travel; the cutter is then put on each contact with
   the smoothed axis - flank: touching the plane through the contact normal to the axis'
   closest normal ``n - (n.a) a`` (the measured normal where no smoothing was needed); end: the
   end face normal to the axis through the contact;
3. one pass per ``max_depth`` of burr height, alternating direction, the last on the nominal;
   on a convex edge (``BurrSpan.roll_deg``) that for each of ``roll_passes`` normals rolling the
   cutter from one face to the other;
4. feed per row at a constant material removal rate (``feed``, ``feed_min``, ``mrr``);
5. per pass: approach point ``clearance`` above the lead-in, a tangent lead-in arc
   (``lead_radius``), the cut, a lead-out arc, a retract point; link waypoints between passes
   and burrs (lifted clear of the part when ``avoid`` gives its distance function).

:func:`spans_from_sweep` turns a :class:`deburr_lab.sweep.SweepResult` (the per-section burr
test of a scanned sweep) into burr spans, so a simulated scan goes all the way to a program.

Examples
--------
>>> import numpy as np
>>> from deburr_lab.robot.path import BurrSpan
>>> x = np.linspace(0.0, 10.0, 11)
>>> span = BurrSpan(np.column_stack([x, 0 * x, 0 * x]), [[0, 0, 1.0]] * 11, [[1.0, 0, 0]] * 11,
...                 np.full(11, 0.5), np.full(11, 0.2))
>>> path = build_toolpath([span], Cutter(placement="end"))
>>> sorted(set(path.kind.tolist())), path.n_cut
(['approach', 'cut', 'lead_in', 'lead_out', 'retract'], 41)
"""
from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.robot import modifiers as mods
from deburr_lab.robot.path import BurrSpan, RobotPath, arclength
from deburr_lab.robot.tool import Cutter, positive, slerp_rows, tangent_travel, unit_rows

__all__ = ["PathOptions", "build_toolpath", "spans_from_sweep", "place_span", "span_tcp"]


@dataclass(frozen=True)
class PathOptions:
    """Options of :func:`build_toolpath` (the ``inspect`` command's path options).

    Parameters
    ----------
    step : float
        Contact spacing along a burr, mm.
    max_tilt_rate : float or None
        Largest turn of the tool axis, deg per mm of travel (None: no smoothing). 5 deg/mm
        leaves a surface curved with radius >= 11.5 mm (57.3 / 5) untouched and spreads a
        section-to-section jump of the fitted normal over a few mm.
    lead_radius : float
        Radius of the lead-in and lead-out arcs, mm.
    lead_step_deg : float
        Largest angle between two arc points.
    clearance : float
        Approach and retract points lie this far above the ends of the lead arcs, mm; link
        waypoints keep this far (plus the cutter radius) from the part when ``avoid`` is given.
    link_step : float
        Spacing of link waypoints, mm.
    max_depth : float or None
        Depth of cut per pass, mm (None: one pass).
    depth_slack : float
        A pass may remove up to this fraction more than ``max_depth`` rather than leave a
        sliver for one more pass (:func:`modifiers.depth_offsets`; 0: strictly within).
    feed, feed_min : float
        Feed range, mm/s (see :func:`modifiers.feed_from_area`). 30 mm/s is a 6 mm four-flute
        end mill at 24,000 rpm and 0.02 mm per tooth (1,920 mm/min); 5 mm/s the slowest feed
        a robot deburring spindle is run at without burning the edge.
    mrr : float, optional
        Material removal rate, mm^3/s (default: ``feed_min`` at the largest removal area).
    travel_feed : float
        Speed of approach, retract and link moves, mm/s.
    order : bool
        Reorder the burrs (:func:`modifiers.order_spans`); False keeps the given order.
    roll_passes : int
        Passes over an edge burr (``BurrSpan.roll_deg > 0``), from one face's normal to the
        other's (:func:`modifiers.roll_normals`); each splits into depth passes as any burr.
    start : (3,) float, optional
        Tool position the ordering starts from.
    """

    step: float = 0.25
    max_tilt_rate: float | None = 5.0
    lead_radius: float = 2.0
    lead_step_deg: float = 15.0
    clearance: float = 5.0
    link_step: float = 20.0
    max_depth: float | None = 1.0
    depth_slack: float = 0.01
    feed: float = 30.0
    feed_min: float = 5.0
    mrr: float | None = None
    travel_feed: float = 100.0
    order: bool = True
    start: tuple | None = None
    roll_passes: int = 3

    def to_dict(self):
        d = asdict(self)
        d["start"] = None if self.start is None else [float(v) for v in self.start]
        return d


def place_span(span, cutter, max_tilt_rate=None):
    """Contact normals, smoothed axes and placement normals of one burr.

    Returns
    -------
    axis : (N, 3) float
        Tool axes, turning by at most ``max_tilt_rate`` deg per mm of contact travel.
    placed : (N, 3) float
        The normal each placement touches: flank and across, ``n - (n.a) a`` normalised (so
        the axis lies in its tangent plane); end, the axis itself.

    The span's own ``placement`` (a bow loop's ``"end"``) overrides the cutter's; a flank span's
    ``tilt_deg`` turns the axis from the travel toward the normal (lead/lag) before smoothing.
    """
    cutter = cutter.with_placement(span.placement)
    axis = cutter.axes(span.normal, span.direction)
    if span.tilt_deg > 0 and cutter.placement == "flank":
        b = np.radians(span.tilt_deg)
        axis = unit_rows(np.cos(b) * axis + np.sin(b) * span.normal, "tilted flank axis")
    axis = mods.limit_rate(axis, arclength(span.contact), max_tilt_rate)
    if cutter.placement == "end":
        return axis, axis
    n = span.normal
    placed = n - np.sum(n * axis, axis=1, keepdims=True) * axis
    return axis, unit_rows(placed, "placement normal (tool axis along the normal?)")


def span_tcp(span, cutter, contact, placed, axis):
    """TCPs of a span's contacts (its own placement; a tilted flank touches at the tip corner)."""
    tool = cutter.with_placement(span.placement)
    if span.tilt_deg > 0 and tool.placement == "flank":
        # with the axis rising from the face the flutes' lowest point is the tip corner: a
        # contact flank_shift up the flutes would put the tip flank_shift sin(tilt) below it
        tool = replace(tool, flank_shift=0.0)
    return tool.tcp(contact, placed, axis)


def _travel(tcp, fallback):
    """Unit direction of travel at the first and last row of a pass."""
    if len(tcp) >= 2:
        d = np.diff(tcp, axis=0)
        norm = np.linalg.norm(d, axis=1)
        good = np.flatnonzero(norm > 1e-9)
        if len(good):
            return d[good[0]] / norm[good[0]], d[good[-1]] / norm[good[-1]]
    f = unit_rows(fallback, "travel")[0]
    return f, f


def _pass_rows(span, cutter, axis, placed, offset, feed, forward, opts, pass_no):
    """Rows (dict of arrays) of one pass: approach, lead-in, cut, lead-out, retract."""
    contact = span.contact + offset[:, None] * placed
    tcp = span_tcp(span, cutter, contact, placed, axis)
    normal, fd = span.normal, feed
    travel_hint = tangent_travel(placed[:1], span.direction[:1])[0]
    if not forward:
        tcp, axis, placed, normal, fd = tcp[::-1], axis[::-1], placed[::-1], normal[::-1], fd[::-1]
        travel_hint = -travel_hint
    t_in, t_out = _travel(tcp, travel_hint)
    # leads and approach off the surface (the placement normal) or, for a cutter standing in a
    # pocket, back up its own axis (``BurrSpan.lead``)
    off = axis if span.lead == "axis" else placed
    lead_in = mods.lead_arc(tcp[0], t_in, off[0], opts.lead_radius, opts.lead_step_deg, True)
    lead_out = mods.lead_arc(tcp[-1], t_out, off[-1], opts.lead_radius, opts.lead_step_deg,
                             False)
    up_in = _up(off[0], t_in)
    up_out = _up(off[-1], t_out)
    approach = lead_in[:1] + opts.clearance * up_in
    retract = lead_out[-1:] + opts.clearance * up_out
    blocks = [("approach", approach, 0, opts.travel_feed), ("lead_in", lead_in, 0, fd[0]),
              ("cut", tcp, None, fd), ("lead_out", lead_out, -1, fd[-1]),
              ("retract", retract, -1, opts.travel_feed)]
    rows = {key: [] for key in ("position", "axis", "normal", "feed", "kind")}
    for kind, pos, at, f in blocks:
        m = len(pos)
        rows["position"].append(pos)
        rows["axis"].append(axis if at is None else np.repeat(axis[at][None], m, 0))
        rows["normal"].append(normal if at is None else np.repeat(normal[at][None], m, 0))
        rows["feed"].append(np.broadcast_to(np.asarray(f, float), m))
        rows["kind"].append(np.full(m, kind, dtype="<U8"))
    out = {k: np.concatenate(v) for k, v in rows.items()}
    out["burr_id"] = np.full(len(out["kind"]), span.burr_id, dtype=np.int64)
    out["pass_no"] = np.full(len(out["kind"]), pass_no, dtype=np.int64)
    return out


def _orientations(span, opts):
    """``[(span, offsets (P, N), areas (P, N))]``: the burr, or its roll over an edge (one span
    per roll normal, each removing an equal share of the area), with its depth passes."""
    if span.roll_deg > 0:
        normals = mods.roll_normals(span.normal, span.direction, span.roll_deg, opts.roll_passes)
        spans = [BurrSpan(span.contact, n, span.direction, span.height,
                          span.area / len(normals), span.burr_id, span.kind, span.edge,
                          placement=span.placement, tilt_deg=span.tilt_deg,
                          lead=span.lead)
                 for n in normals]
    else:
        spans = [span]
    out = []
    for sp in spans:
        off = mods.depth_offsets(sp.height, opts.max_depth, opts.depth_slack)
        out.append((sp, off, mods.pass_areas(sp.height, sp.area, off)))
    return out


def _up(normal, travel):
    n = np.asarray(normal, float) - (np.asarray(normal, float) @ travel) * travel
    return n / np.linalg.norm(n)


def _link_rows(prev, nxt, burr_id, opts, distance, clearance):
    """Link waypoints from the last row of ``prev`` to the first row of ``nxt``."""
    a, b = prev["position"][-1], nxt["position"][0]
    up = prev["normal"][-1] + nxt["normal"][0]
    if np.linalg.norm(up) < 1e-6:
        up = prev["axis"][-1]
    pts = mods.link_points(a, b, up, opts.link_step, clearance, distance,
                           min_points=1 if burr_id < 0 else 0)
    m = len(pts)
    f = np.arange(1, m + 1) / (m + 1)
    axis = slerp_rows(np.repeat(prev["axis"][-1][None], m, 0),
                            np.repeat(nxt["axis"][0][None], m, 0), f)
    normal = slerp_rows(np.repeat(prev["normal"][-1][None], m, 0),
                              np.repeat(nxt["normal"][0][None], m, 0), f)
    return {"position": pts, "axis": axis, "normal": normal,
            "feed": np.full(m, opts.travel_feed), "kind": np.full(m, "link", dtype="<U8"),
            "burr_id": np.full(m, burr_id, dtype=np.int64), "pass_no": np.zeros(m, np.int64)}


def build_toolpath(spans, cutter=None, options=None, avoid=None, **overrides):
    """Build the robot path that cuts every burr (see the module docstring for the steps).

    Parameters
    ----------
    spans : sequence of BurrSpan
    cutter : Cutter, optional
        Tool geometry and placement (default ``Cutter()``: flank, 6 mm end mill); a span's own
        ``placement`` overrides it for that burr (bow loops: end).
    options : PathOptions, optional
    avoid : callable, optional
        ``avoid(points (K, 3)) -> (K,) distance to the part`` (e.g.
        :func:`deburr_lab.robot.collision.distance_function` of the nominal mesh): link
        waypoints are lifted ``clearance + radius`` clear of it.
    **overrides
        Fields of :class:`PathOptions` (``step=0.1``, ...).

    Returns
    -------
    RobotPath
        ``meta`` holds the cutter, the options and the removal rate used.
    """
    cutter = Cutter() if cutter is None else cutter
    opts = options or PathOptions()
    if overrides:
        unknown = sorted(set(overrides) - set(PathOptions.__dataclass_fields__))
        if unknown:
            raise DataError(None, f"unknown path option(s) {unknown}")
        opts = replace(opts, **overrides)
    spans = list(spans)
    if not spans:
        raise DataError(None, "no burrs to cut")
    for name in ("lead_radius", "clearance", "link_step", "travel_feed", "step"):
        positive(getattr(opts, name), name)
    spans = [mods.resample_span(sp, opts.step) for sp in spans]
    if opts.order:
        spans = mods.order_spans(spans, start=opts.start)
    plans = [_orientations(sp, opts) for sp in spans]
    a_max = max(float(a.max(initial=0.0)) for plan in plans for _, _, a in plan)
    _, mrr = mods.feed_from_area(np.array([a_max]), opts.feed, opts.feed_min, opts.mrr)
    groups = []
    for plan in plans:
        k = 0
        for sp, off, area in plan:
            axis, placed = place_span(sp, cutter, opts.max_tilt_rate)
            for j in range(len(off)):
                feed, _ = mods.feed_from_area(area[j], opts.feed, opts.feed_min, mrr)
                groups.append(_pass_rows(sp, cutter, axis, placed, off[j], feed, k % 2 == 0,
                                         opts, k + 1))
                k += 1
    rows = [groups[0]]
    clearance = opts.clearance + cutter.radius
    for prev, nxt in zip(groups[:-1], groups[1:]):
        same = prev["burr_id"][0] == nxt["burr_id"][0]
        rows.append(_link_rows(prev, nxt, int(prev["burr_id"][0]) if same else -1, opts, avoid,
                               clearance))
        rows.append(nxt)
    cat = {k: np.concatenate([r[k] for r in rows]) for k in rows[0]}
    meta = {"cutter": cutter.to_dict(), "options": opts.to_dict(), "mrr_mm3_s": float(mrr),
            "n_burrs": len(spans), "n_passes": len(groups)}
    return RobotPath(position=cat["position"], axis=cat["axis"], normal=cat["normal"],
                     feed=cat["feed"], burr_id=cat["burr_id"], pass_no=cat["pass_no"],
                     kind=cat["kind"], meta=meta).validate()


def spans_from_sweep(result, tangent=None, min_sections=1):
    """Burr spans from a scanned sweep: each run of engaged sections is one burr.

    Parameters
    ----------
    result : deburr_lab.sweep.SweepResult
        Per section: contact point on the fitted nominal, contact normal, burr height and
        area; ``engaged`` marks the burr sections widened by the sweep's lead-in/out margin.
    tangent : (F, 3) float, optional
        Direction of the section path at each section (the section frames' y). Default: the
        sweep's flank axis (which is that tangent), else the contacts' finite differences.
    min_sections : int
        Shorter runs are dropped.

    Returns
    -------
    list of BurrSpan
        ``burr_id`` 0, 1, ... in the order of the sections; ``edge`` 0.
    """
    ok = np.asarray(result.ok, bool)
    engaged = np.asarray(result.engaged, bool) & ok
    if tangent is None:
        if result.mode == "flank":
            tangent = np.asarray(result.axis, float)
        else:
            tangent = np.gradient(np.asarray(result.contact, float), axis=0)
    tangent = np.asarray(tangent, float)
    if tangent.shape != np.asarray(result.contact).shape:
        raise DataError(None, f"tangent must be (F, 3) like the sweep's contacts, got {tangent.shape}")
    edges = np.diff(np.concatenate([[0], engaged.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    spans = []
    for i0, i1 in zip(starts, stops):
        if i1 - i0 < max(int(min_sections), 1):
            continue
        sl = slice(i0, i1)
        height = np.where(result.burr[sl], np.asarray(result.height, float)[sl], 0.0)
        area = np.where(result.burr[sl], np.asarray(result.area, float)[sl], 0.0)
        spans.append(BurrSpan(result.contact[sl], result.normal[sl], tangent[sl], height, area,
                              burr_id=len(spans), kind="line", edge=0))
    return spans
