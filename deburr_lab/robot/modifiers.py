"""Path modifiers (issue 15, requirement 2): each a small function with one option and a default.

- :func:`resample_span` - uniform spacing of the contacts (``step``).
- :func:`limit_rate` - tool-axis smoothing with a bounded angular rate (``max_tilt_rate``, deg/mm).
- :func:`lead_arc` - tangent lead-in / lead-out arcs in the plane of motion (``lead_radius``).
- :func:`link_points` - link waypoints between burrs, lifted to ``clearance`` when a distance
  function of the part is given.
- :func:`depth_offsets` - passes when a burr is higher than ``max_depth``.
- :func:`feed_from_area` - feed at a constant material removal rate (``feed``, ``feed_min``).
- :func:`order_spans` - nearest-neighbour chaining of the burrs along the part's edges.
- :func:`roll_normals` - passes that roll the cutter over a convex edge, face to face.
- :func:`bow_span`, :func:`bow_over` - a bow-shaped (boustrophedon) loop over a gate or riser, as
  the paper does.

:func:`deburr_lab.robot.build.build_toolpath` chains them. Every function is deterministic.

Examples
--------
>>> import numpy as np
>>> depth_offsets(np.array([0.5, 2.5]), 1.0).tolist()
[[0.0, 1.5], [0.0, 0.5], [0.0, 0.0]]
>>> feed, mrr = feed_from_area(np.array([0.1, 0.4, 0.0]), feed=30.0, feed_min=5.0)
>>> feed.tolist(), round(mrr, 3)
([20.0, 5.0, 30.0], 2.0)
"""
from __future__ import annotations

import math

import numpy as np

from deburr_lab.cad.regions import gate_region
from deburr_lab.errors import DataError
from deburr_lab.robot.path import BurrSpan, arclength
from deburr_lab.robot.tool import positive, slerp_rows, unit_rows

# A burr this fraction of max_depth higher than a whole number of depths is cut in that number
# of passes, each removing up to 1 % more than max_depth (the scan measures heights to ~0.1 %).
DEPTH_SLACK = 0.01

__all__ = ["DEPTH_SLACK", "resample_span", "limit_rate", "rotate_toward", "lead_arc", "link_points",
           "depth_offsets", "pass_areas", "feed_from_area", "order_spans", "bow_span", "bow_over",
           "roll_normals",
           "angles_deg"]


def angles_deg(a, b):
    """Angles (deg) between rows of ``a`` and ``b`` (both (N, 3) unit vectors)."""
    c = np.clip(np.sum(np.asarray(a) * np.asarray(b), axis=1), -1.0, 1.0)
    return np.degrees(np.arccos(c))


def resample_span(span, step):
    """The burr with contacts uniformly spaced along their polyline, at most ``step`` mm apart.

    The spacing is ``L / ceil(L / step)`` for a burr of length ``L`` (both ends kept); contacts,
    heights and areas are interpolated linearly, normals and directions by normalised lerp. A
    chord between two input contacts ``h`` apart sits ``h**2 / (8 R)`` inside a surface curved
    with radius ``R`` (1.25 um for 1 mm sections on R = 100 mm).

    Parameters
    ----------
    span : BurrSpan
    step : float
        mm.

    Returns
    -------
    BurrSpan
    """
    step = positive(step, "step")
    s = arclength(span.contact)
    if len(span) < 2 or s[-1] <= 0:
        return span
    n = max(int(math.ceil(s[-1] / step - 1e-9)), 1)
    target = np.linspace(0.0, s[-1], n + 1)
    # segment of each target (ties at shared vertices go to the later segment; s is monotone)
    seg = np.clip(np.searchsorted(s, target, side="right") - 1, 0, len(s) - 2)
    length = s[seg + 1] - s[seg]
    f = np.where(length > 0, (target - s[seg]) / np.where(length > 0, length, 1.0), 0.0)

    def lerp(a):
        return a[seg] + f.reshape((-1,) + (1,) * (a.ndim - 1)) * (a[seg + 1] - a[seg])

    return BurrSpan(lerp(span.contact), slerp_rows(span.normal[seg], span.normal[seg + 1], f),
                    slerp_rows(span.direction[seg], span.direction[seg + 1], f),
                    lerp(span.height), lerp(span.area), span.burr_id, span.kind, span.edge,
                    span.roll_deg, span.placement, span.tilt_deg, span.lead)


def rotate_toward(u, w, max_angle):
    """Unit vector ``u`` turned toward unit ``w`` by at most ``max_angle`` radians (3-tuples).

    Antiparallel ``u``, ``w`` turn about a fixed perpendicular of ``u`` (deterministic).
    """
    c = max(-1.0, min(1.0, u[0] * w[0] + u[1] * w[1] + u[2] * w[2]))
    angle = math.acos(c)
    if angle <= max_angle:
        return w
    if angle > math.pi - 1e-9:
        # any perpendicular of u: the cross product with its least aligned basis vector
        k = min(range(3), key=lambda i: abs(u[i]))
        e = [0.0, 0.0, 0.0]
        e[k] = 1.0
        p = (u[1] * e[2] - u[2] * e[1], u[2] * e[0] - u[0] * e[2], u[0] * e[1] - u[1] * e[0])
    else:
        p = (w[0] - c * u[0], w[1] - c * u[1], w[2] - c * u[2])
    norm = math.sqrt(p[0] ** 2 + p[1] ** 2 + p[2] ** 2)
    cm, sm = math.cos(max_angle), math.sin(max_angle)
    return tuple(cm * u[i] + sm * p[i] / norm for i in range(3))


def _clamp(vectors, steps):
    out = [tuple(vectors[0])]
    for v, step in zip(vectors[1:], steps):
        out.append(rotate_toward(out[-1], tuple(v), step))
    return np.asarray(out, dtype=float)


def limit_rate(vectors, s, max_rate_deg):
    """Smooth unit vectors so that they turn by at most ``max_rate_deg`` degrees per mm of ``s``.

    Each vector is turned toward its neighbours, never flipped: a forward pass and a backward
    pass each turn every vector toward the input as far as the bound allows from the one before
    it; their normalised mean centres the turn on the input's own (a lone jump is spread over
    both sides of it), and a last forward pass guarantees the bound exactly. A sequence that
    already keeps the bound is returned unchanged.

    Parameters
    ----------
    vectors : (N, 3) float
        Unit vectors (tool axes), e.g. along a burr.
    s : (N,) float
        Arc length of each vector's point, mm (non-decreasing).
    max_rate_deg : float or None
        Bound, deg/mm; None or inf: no smoothing.

    Returns
    -------
    (N, 3) float
        Unit vectors with ``angle(v[i], v[i+1]) <= max_rate_deg * (s[i+1] - s[i])``.

    Examples
    --------
    >>> v = np.array([[0, 0, 1.0], [0, 0, 1.0], [1.0, 0, 0], [1.0, 0, 0]])
    >>> out = limit_rate(v, np.arange(4.0), 30.0)
    >>> angles_deg(out[:-1], out[1:]).round(6).tolist()
    [15.0, 30.0, 15.0]
    >>> angles_deg(out, v).round(6).tolist()
    [15.0, 30.0, 30.0, 15.0]
    """
    v = unit_rows(vectors, "vectors")
    s = np.asarray(s, dtype=float)
    if s.shape != (len(v),):
        raise DataError(None, f"s must have one value per vector ({len(v)}), got {s.shape}")
    if max_rate_deg is None or not math.isfinite(float(max_rate_deg)) or len(v) < 2:
        return v
    rate = positive(max_rate_deg, "max_tilt_rate")
    ds = np.diff(s)
    if np.any(ds < -1e-9):
        raise DataError(None, "arc length s must be non-decreasing")
    steps = np.radians(rate) * np.maximum(ds, 0.0)
    if np.all(angles_deg(v[:-1], v[1:]) <= np.degrees(steps) + 1e-12):
        return v
    forward = _clamp(v, steps)
    backward = _clamp(v[::-1], steps[::-1])[::-1]
    mean = forward + backward
    norm = np.linalg.norm(mean, axis=1, keepdims=True)
    mean = np.where(norm > 1e-9, mean / np.maximum(norm, 1e-300), forward)
    return _clamp(mean, steps)


def lead_arc(point, travel, normal, radius, max_step_deg=15.0, entry=True):
    """A quarter-circle lead-in or lead-out: tangent to the travel, in the plane of travel and normal.

    Entry: from ``radius`` behind and ``radius`` above ``point`` down onto it, arriving along
    ``travel``. Exit: from ``point`` on along ``travel``, turning up to ``radius`` ahead and
    above. The arc bulges away from the surface (it stays above the tangent plane at ``point``).

    Parameters
    ----------
    point : (3,) float
        First (entry) or last (exit) cut TCP.
    travel : (3,) float
        Direction of travel there.
    normal : (3,) float
        Outward normal there (its part along ``travel`` is ignored).
    radius : float
        mm.
    max_step_deg : float
        Largest angle between two arc points.
    entry : bool

    Returns
    -------
    (M, 3) float
        The arc's points, ``point`` itself excluded, in the order of motion.

    Examples
    --------
    >>> lead_arc([0, 0, 0], [1, 0, 0], [0, 0, 1], 2.0, max_step_deg=45).round(3).tolist()
    [[-2.0, 0.0, 2.0], [-1.414, 0.0, 0.586]]
    """
    p = np.asarray(point, dtype=float)
    t = unit_rows(travel, "travel")[0]
    n = np.asarray(normal, dtype=float)
    n = n - (n @ t) * t
    n = unit_rows(n, "lead arc normal (along the travel?)")[0]
    radius = positive(radius, "lead_radius")
    m = max(int(math.ceil(90.0 / positive(max_step_deg, "max_step_deg") - 1e-9)), 1)
    centre = p + radius * n
    if entry:
        phi = 0.5 * np.pi * (1.0 - np.arange(m) / m)
        sign = -1.0
    else:
        phi = 0.5 * np.pi * np.arange(1, m + 1) / m
        sign = 1.0
    return (centre - radius * np.cos(phi)[:, None] * n
            + sign * radius * np.sin(phi)[:, None] * t)


def link_points(start, end, up, link_step, clearance=0.0, distance=None, min_points=0,
                max_lift=500.0):
    """Waypoints of a link move from ``start`` to ``end`` (both excluded).

    Points every ``link_step`` mm along the segment (at least ``min_points``). With ``distance``
    (a callable giving the distance of (K, 3) points to the part) each waypoint is lifted along
    ``up`` until it is ``clearance`` mm from the part; without it the link is straight.

    Returns
    -------
    (K, 3) float
    """
    a, b = np.asarray(start, float), np.asarray(end, float)
    link_step = positive(link_step, "link_step")
    k = max(int(math.ceil(np.linalg.norm(b - a) / link_step - 1e-9)) - 1, int(min_points), 0)
    if k == 0 and distance is not None:
        # a short link can still pass the part too closely (round an edge): then lift its middle
        probe = a + np.linspace(0.0, 1.0, 9)[:, None] * (b - a)
        k = int(np.any(np.asarray(distance(probe), dtype=float) < clearance - 1e-6))
    if k == 0:
        return np.empty((0, 3))
    f = np.arange(1, k + 1) / (k + 1)
    pts = a + f[:, None] * (b - a)
    if distance is None:
        return pts
    up = unit_rows(up, "link lift direction")[0]
    lifted = np.zeros(k)
    for _ in range(64):
        d = np.asarray(distance(pts), dtype=float)
        low = d < clearance - 1e-6
        if not low.any():
            break
        step = np.where(low, clearance - d + 0.1, 0.0)
        lifted += step
        if np.any(lifted > max_lift):
            raise DataError(None, f"a link move cannot be lifted {clearance:g} mm clear of the "
                                  f"part within {max_lift:g} mm")
        pts = pts + step[:, None] * up
    # a lifted waypoint between two low ones would make a bump: lift the link as one
    if lifted.any():
        pts = a + f[:, None] * (b - a) + lifted.max() * up
    return pts


def depth_offsets(height, max_depth, slack=DEPTH_SLACK):
    """Height above the nominal of each pass, for burrs higher than the depth of cut.

    Pass ``k`` (1-based) of ``n`` runs ``max(h - k * step, 0)`` above the nominal, so each pass
    removes at most ``step`` and the last runs on the nominal. ``n = ceil(h_max / max_depth)``
    for the highest contact, and ``step = max_depth`` - except that a burr at most ``slack``
    (default :data:`DEPTH_SLACK`, 1 %) of a depth higher than a whole number of depths gets no
    extra pass for that sliver: its passes share it (``step = h_max / n``, at most 1 % over
    ``max_depth``). A 3 mm gate measured 3.0014 mm high is cut in three passes, not four with a
    1.4 um last one; ``slack=0`` keeps every pass within ``max_depth``.

    Parameters
    ----------
    height : (N,) float
        Burr heights, mm.
    max_depth : float or None
        Depth of cut, mm; None: one pass on the nominal.
    slack : float
        Fraction of ``max_depth`` a pass may exceed it by instead of adding a pass.

    Returns
    -------
    (P, N) float
    """
    h = np.asarray(height, dtype=float)
    if max_depth is None:
        return np.zeros((1, len(h)))
    d = positive(max_depth, "max_depth")
    top = float(h.max(initial=0.0))
    if not (0.0 <= slack < 1.0):
        raise DataError(None, f"depth slack must be in [0, 1), got {slack!r}")
    n = max(int(math.ceil(top / d - slack - 1e-9)), 1)
    step = max(d, top / n)
    k = np.arange(1, n + 1)[:, None]
    return np.maximum(h[None, :] - k * step, 0.0)


def pass_areas(height, area, offsets):
    """Cross-section area each pass removes, (P, N) mm^2.

    The burr's area is split among the passes in proportion to the height each removes (the
    area of a slice of a burr of uniform width; a fin narrowing to the top is slightly
    overestimated in the first passes).
    """
    h = np.asarray(height, dtype=float)
    a = np.asarray(area, dtype=float)
    top = np.vstack([h[None, :], offsets[:-1]])
    removed = top - offsets
    frac = np.where(h > 0, removed / np.where(h > 0, h, 1.0), 0.0)
    return frac * a[None, :]


def feed_from_area(area, feed, feed_min, mrr=None):
    """Feed at a constant material removal rate ``Q``: ``clip(Q / area, feed_min, feed)``.

    A constant removal rate keeps the cutting force and spindle load steady: a burr twice as
    large is cut half as fast. ``Q`` defaults to ``feed_min * max(area)``: the largest removal
    area runs at ``feed_min``, smaller ones faster, up to ``feed``; no area (air) runs at
    ``feed``.

    Parameters
    ----------
    area : (N,) float
        Removal area across the travel, mm^2 (mm^3 per mm of travel).
    feed, feed_min : float
        mm/s; ``feed >= feed_min > 0``.
    mrr : float, optional
        ``Q`` in mm^3/s.

    Returns
    -------
    feed : (N,) float
    mrr : float
        The ``Q`` used.
    """
    a = np.asarray(area, dtype=float)
    hi = positive(feed, "feed")
    lo = positive(feed_min, "feed_min")
    if lo > hi:
        raise DataError(None, f"feed_min ({lo:g}) must not exceed feed ({hi:g})")
    q = lo * float(a.max(initial=0.0)) if mrr is None else positive(mrr, "mrr")
    with np.errstate(divide="ignore"):
        v = np.where(a > 0, q / np.where(a > 0, a, 1.0), hi)
    return np.clip(v, lo, hi), q


def order_spans(spans, start=None):
    """The burrs in cutting order: nearest-neighbour chaining along the part's edges.

    From the current tool position (``start``, or the first burr's first contact), the next
    burr is the nearest by either end among those on the same edge (``BurrSpan.edge``), and
    when none is left there, the nearest of all; a ``line`` burr is entered at its nearer end
    (and reversed if that is its last contact), an ``area`` burr (a bow loop) at its first.
    Burrs along one edge are thus cut in order along it, and the jumps between edges are short.

    Returns
    -------
    list of BurrSpan
    """
    left = list(spans)
    if not left:
        return []
    here = np.asarray(left[0].contact[0] if start is None else start, dtype=float)
    edge = None
    out = []
    while left:
        same = [k for k, sp in enumerate(left) if edge is not None and sp.edge == edge >= 0]
        pool = same or range(len(left))
        best, best_d, best_rev = None, math.inf, False
        for k in pool:
            sp = left[k]
            d0 = float(np.linalg.norm(sp.contact[0] - here))
            d1 = float(np.linalg.norm(sp.contact[-1] - here)) if sp.kind == "line" else math.inf
            d, rev = (d1, True) if d1 < d0 else (d0, False)
            if d < best_d - 1e-12:
                best, best_d, best_rev = k, d, rev
        sp = left.pop(best)
        sp = sp.reversed() if best_rev else sp
        out.append(sp)
        here, edge = sp.contact[-1], sp.edge
    return out


def bow_span(centre, normal, size, step_over, height, width=None, direction=None, step=0.5,
             burr_id=0, edge=-1):
    """A gate or riser as a bow-shaped loop of contacts over its area (paper Sec. 2.1 step 2).

    The loop is :func:`deburr_lab.cad.regions.gate_region` (passes ``step_over`` mm apart,
    alternating in sense, joined at their ends) resampled every ``step`` mm, on the plane through
    ``centre`` normal to ``normal`` (a gate face). Cut it with the ``end`` placement.

    Parameters
    ----------
    centre : (3,) float
        Centre of the area on the nominal face.
    normal : (3,) float
        Outward face normal.
    size : (2,) float
        Lengths of the area along ``direction`` and across it, mm (make them cover the burr
        plus a cutter radius so that the end face clears its rim).
    step_over : float
        Distance between passes, mm (below the cutter diameter so that the bands overlap).
    height : float
        Burr height above the face, mm.
    width : float, optional
        Width the end face engages (default ``step_over``); the removal area is
        ``height * width``.
    direction : (3,) float, optional
        Pass direction (default: ``gate_region``'s).
    step : float
        Contact spacing, mm.

    Returns
    -------
    BurrSpan
        ``kind="area"``, ``placement="end"`` (face milling whatever the path's placement);
        directions are the loop's tangents.
    """
    region = gate_region(centre=centre, size=size, step=positive(step_over, "step_over"),
                         normal=normal, direction=direction)
    width = step_over if width is None else positive(width, "width")
    pts = region.path
    tangent = np.diff(pts, axis=0)
    tangent /= np.linalg.norm(tangent, axis=1, keepdims=True)
    s = arclength(pts)
    n = max(int(math.ceil(s[-1] / positive(step, "step") - 1e-9)), 1)
    target = np.linspace(0.0, s[-1], n + 1)
    seg = np.clip(np.searchsorted(s, target, side="right") - 1, 0, len(s) - 2)
    f = (target - s[seg]) / (s[seg + 1] - s[seg])
    contact = pts[seg] + f[:, None] * (pts[seg + 1] - pts[seg])
    up = np.broadcast_to(region.up[0], contact.shape)
    return BurrSpan(contact, up, tangent[seg], np.full(len(contact), float(height)),
                    np.full(len(contact), float(height) * width), burr_id, "area", edge,
                    placement="end")


def bow_over(points, normal, height, radius, step_over=None, step=0.5, margin=0.5, burr_id=0,
             edge=-1):
    """A bow loop (:func:`bow_span`) that covers a gate's or riser's footprint with the end face.

    The loop's passes run along the footprint's main direction, at most ``step_over`` apart
    (default the cutter radius: the end face's bands overlap by half), over the footprint's
    extent plus ``margin`` at both ends; across, the outer passes lie 0.9 radius inside its
    sides. Every footprint point is then within 0.9 radius of the TCP path, under the end face.

    Parameters
    ----------
    points : (K, 3) float
        Footprint of the burr on the nominal face (e.g. its base outline or burr points).
    normal : (3,) float
        Outward face normal.
    height : float
        Burr height above the face, mm.
    radius : float
        Cutter radius, mm.

    Returns
    -------
    BurrSpan
        ``kind="area"``.
    """
    pts = np.asarray(points, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 1 or not np.isfinite(pts).all():
        raise DataError(None, f"footprint must be (K >= 1, 3) finite points, got {pts.shape}")
    n = unit_rows(normal, "gate normal")[0]
    radius = positive(radius, "radius")
    step_over = radius if step_over is None else positive(step_over, "step_over")
    flat = pts - np.outer((pts - pts.mean(axis=0)) @ n, n)
    centred = flat - flat.mean(axis=0)
    if len(pts) >= 2 and np.linalg.norm(centred) > 1e-9:
        direction = np.linalg.svd(centred, full_matrices=False)[2][0]
    else:
        seed = np.eye(3)[int(np.argmin(np.abs(n)))]
        direction = np.cross(n, seed)
    direction = direction - (direction @ n) * n
    direction /= np.linalg.norm(direction)
    across = np.cross(n, direction)
    u, v = centred @ direction, centred @ across
    centre = flat.mean(axis=0) + 0.5 * (u.max() + u.min()) * direction \
        + 0.5 * (v.max() + v.min()) * across
    length = max(float(u.max() - u.min()) + 2.0 * margin, 1e-3)
    width = float(v.max() - v.min())
    # the outer passes 0.9 radius inside the sides, so that their bands reach over them
    half = max(0.5 * width - 0.9 * radius, 0.0)
    if half <= 0:
        n_pass, spacing = 1, step_over
    else:
        n_pass = int(math.ceil(2.0 * half / step_over - 1e-9)) + 1
        spacing = 2.0 * half / (n_pass - 1)
    engaged = min(2.0 * radius, max(width, spacing))
    return bow_span(centre, n, (length, 2.0 * half * (1 + 1e-9) if half > 0 else 1e-9), spacing,
                    height, width=engaged, direction=direction, step=step, burr_id=burr_id,
                    edge=edge)


def roll_normals(normal, direction, roll_deg, passes=3):
    """Normals of the passes that roll the cutter over a convex edge, one face to the other.

    The edge's bisector ``normal`` turned about ``direction`` by ``passes`` angles evenly from
    ``-roll_deg`` to ``+roll_deg`` (the two faces' normals at the ends). Each pass's cutter lies
    on the plane through the edge normal to its normal: every such plane passes the edge outside
    the part (between the faces' own planes), so no pass gouges, and the outer two shave what
    stands above each face - the bead's flanks, which one pass on the bisector leaves.

    Parameters
    ----------
    normal, direction : (N, 3) float
        Unit bisectors and edge directions.
    roll_deg : float
    passes : int
        Odd, >= 3 (3: both faces and the bisector).

    Returns
    -------
    (P, N, 3) float

    Examples
    --------
    >>> roll_normals([[0, 0, 1.0]], [[1.0, 0, 0]], 45.0).round(6).tolist()
    [[[0.0, 0.707107, 0.707107]], [[0.0, 0.0, 1.0]], [[0.0, -0.707107, 0.707107]]]
    """
    n = unit_rows(normal, "edge bisector")
    t = unit_rows(direction, "edge direction")
    t = t - np.sum(t * n, axis=1, keepdims=True) * n
    t = unit_rows(t, "edge direction (along the bisector?)")
    if int(passes) < 3 or int(passes) % 2 == 0:
        raise DataError(None, f"roll passes must be odd and >= 3, got {passes!r}")
    angles = np.radians(np.linspace(-roll_deg, roll_deg, int(passes)))
    # Rodrigues about t (t is normal to n): n cos a + (t x n) sin a
    txn = np.cross(t, n)
    return np.cos(angles)[:, None, None] * n[None] + np.sin(angles)[:, None, None] * txn[None]

