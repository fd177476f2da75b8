"""Nominal section outlines and burr outlines, in this world's own terms.

Every nominal shape is a dense polyline ``(K, 2)`` from x = -SPAN to x = +SPAN, air on its left
(see :mod:`tests.world.optics`), plus a small dict of the truth in the shape's own parameters.
Burrs are written into the outline as extra material: an outline piece that leaves the nominal
surface at one foot and comes back at the other, labelled with the burr's number, so that the
ray casting sees overhangs and hides what lies under them.

None of this imports deburr_lab: the shapes, their parameters and the burr forms are chosen to
differ from :mod:`deburr_lab.sim.synthetic` (which displaces sampled points along the normal by a
triangle, a half cosine or a flat-topped fin).
"""
import numpy as np

__all__ = ["SPAN", "SHAPES", "MULTI_LEVEL", "FAMILY_HINT", "nominal", "BURR_FORMS", "burr_piece",
           "insert_piece", "vertex_bead", "densify", "arclength"]

# Half-width of every nominal outline, mm: past the widest field (39 mm) at any depth.
SPAN = 30.0
# Vertex spacing of curved outlines, mm: an arc of radius 20 mm sampled this finely is off by
# step**2 / (8 r) = 2.5e-6 mm between vertices, 1000x below the smallest noise (2 um).
STEP = 0.02

SHAPES = ("flat", "incline", "crown", "arc", "corner", "step", "plate", "rib")
MULTI_LEVEL = ("step", "plate", "rib")
#: The deburr_lab model family a shape is exactly (None: several levels, no single family).
FAMILY_HINT = {"flat": "line", "incline": "line", "crown": "poly4", "arc": "circle",
               "corner": "corner", "step": None, "plate": None, "rib": None}


def arclength(v):
    """(K,) cumulative arc length of a polyline (K, 2)."""
    return np.r_[0.0, np.cumsum(np.hypot(*np.diff(v, axis=0).T))]


def _graph(fz, x_lo=-SPAN, x_hi=SPAN):
    x = np.arange(x_lo, x_hi + 0.5 * STEP, STEP)
    return np.column_stack((x, fz(x)))


def _line(rng, steep):
    angle = np.deg2rad(rng.uniform(6.0, 38.0) * rng.choice([-1, 1]) if steep
                       else rng.uniform(-2.5, 2.5))
    z0 = rng.uniform(-6.0, 6.0)
    params = {"angle_deg": float(np.rad2deg(angle)), "z0": float(z0)}
    return np.array([[-SPAN, z0 - SPAN * np.tan(angle)], [SPAN, z0 + SPAN * np.tan(angle)]]), params


def _crown(rng):
    """A quartic crown: sag h over the half field, an asymmetric cubic lean and a flattening."""
    half = 19.5
    h = rng.uniform(0.4, 3.0) * rng.choice([-1, 1])
    lean = rng.uniform(-0.3, 0.3) * abs(h)
    flat = rng.uniform(0.0, 0.6)          # share of the sag carried by the quartic term
    tilt = rng.uniform(-0.15, 0.15)
    z0 = rng.uniform(-5.0, 5.0)
    c = np.array([z0, tilt, -h * (1 - flat) / half**2, lean / half**3, -h * flat / half**4])
    params = {"coeffs": c.tolist(), "sag": float(h)}
    return _graph(lambda x: np.polynomial.polynomial.polyval(x, c)), params


def _arc(rng):
    """A circular arc: a lying cylinder (convex) or a wide fillet (concave)."""
    convex = bool(rng.random() < 0.6)
    r = rng.uniform(24.0, 80.0) if convex else rng.uniform(30.0, 120.0)
    xc = rng.uniform(-3.0, 3.0)
    top = rng.uniform(-4.0, 8.0) if convex else rng.uniform(-12.0, -2.0)
    zc = top - r if convex else top + r
    # keep the arc's slope within 60 degrees over the field, extend it flat beyond (a real
    # cylinder lies on a table; the table is out of range or out of the field)
    reach = min(r * np.sin(np.deg2rad(60.0)), SPAN)
    x = np.arange(xc - reach, xc + reach + 0.5 * STEP, STEP)
    dz = np.sqrt(np.maximum(r * r - (x - xc) ** 2, 0.0))
    z = zc + dz if convex else zc - dz
    v = np.column_stack((x, z))
    ends = np.array([[-SPAN - 5.0, v[0, 1]], [SPAN + 5.0, v[-1, 1]]])
    v = np.vstack((ends[:1], v, ends[1:]))
    return v, {"xc": float(xc), "zc": float(zc), "r": float(r), "convex": convex}


# Highest z of any outline, mm: just above the near end of the LJ-X8080's range (+20.5 mm).
TOP = 21.5


def _ray_end(xv, zv, angle, length=80.0):
    """End of a face leaving the vertex at ``angle``, cut at z = TOP, and a point beyond it
    (a plateau at TOP, or the face's own continuation) out to |x| = SPAN + 5."""
    c, s = np.cos(angle), np.sin(angle)
    if s > 0:
        length = min(length, (TOP - zv) / s)
    end = np.array([xv + length * c, zv + length * s])
    beyond = np.array([np.sign(c) * (SPAN + 5.0), end[1]]) if s > 0 else end + 5.0 * np.array([c, s])
    return end, beyond


def _corner(rng, bend_deg=None, convex=None, fraction=None, head_half_width=None):
    """Two rays from a vertex: bend = 180 deg minus the interior angle."""
    bend = rng.uniform(10.0, 170.0) if bend_deg is None else float(bend_deg)
    convex = bool(rng.random() < 0.6) if convex is None else bool(convex)
    limit = 85.0      # steepest face the fan and the camera still see (Head.max_incidence_deg)
    room = max(0.0, limit - 0.5 * bend)
    tilt = rng.uniform(-min(room, 25.0), min(room, 25.0))
    sign = 1.0 if convex else -1.0
    a1 = np.deg2rad(tilt + sign * 0.5 * bend)      # slope angle of the left face
    a2 = np.deg2rad(tilt - sign * 0.5 * bend)      # slope angle of the right face
    f = rng.uniform(0.2, 0.8) if fraction is None else float(fraction)
    steep = 0.5 * bend > 45.0
    zv = (rng.uniform(4.0, 14.0) if convex else rng.uniform(-14.0, -4.0)) if steep else \
        rng.uniform(-6.0, 6.0)
    half = 15.0 if head_half_width is None else head_half_width
    xv = (2.0 * f - 1.0) * half * (0.3 if steep else 0.8)
    # a face that rises ends in a plateau at TOP: no part stands above the head's window
    left = _ray_end(xv, zv, np.pi + a1)
    right = _ray_end(xv, zv, a2)
    v = np.array([left[1], left[0], [xv, zv], right[0], right[1]])
    params = {"xv": float(xv), "zv": float(zv), "bend_deg": float(bend), "convex": convex,
              "angle1_deg": float(np.rad2deg(a1)), "angle2_deg": float(np.rad2deg(a2)),
              "fraction": float(f)}
    return v, params


def _levels(rng, kind):
    """Multi-level sections: a step, a plate on a base, a rib; walls 75-90 degrees."""
    base = rng.uniform(-8.0, 2.0)
    tilt = np.tan(np.deg2rad(rng.uniform(-3.0, 3.0)))
    if kind == "step":
        xw = rng.uniform(-8.0, 8.0)
        h = rng.uniform(0.5, 8.0) * rng.choice([-1, 1])
        edges = [(xw, h)]
    elif kind == "plate":
        width = rng.uniform(0.3, 0.7) * 36.0
        x1 = rng.uniform(-18.0, 18.0 - width)
        h = rng.uniform(0.5, 5.0)
        edges = [(x1, h), (x1 + width, -h)]
    else:
        width = rng.uniform(1.0, 4.0)
        x1 = rng.uniform(-10.0, 10.0 - width)
        h = rng.uniform(1.0, 5.0)
        edges = [(x1, h), (x1 + width, -h)]
    pts, z = [[-SPAN, base - SPAN * tilt]], base
    levels, x_prev = [], -SPAN
    for xe, dh in edges:
        lean = np.tan(np.deg2rad(90.0 - rng.uniform(75.0, 90.0)))  # wall lean, as dx per dz
        top = z + tilt * xe
        levels.append((x_prev, xe, float(z)))
        x_end = xe + abs(dh) * lean * np.sign(dh)
        pts += [[xe, top], [x_end, top + dh]]
        z += dh
        x_prev = x_end
    levels.append((x_prev, SPAN, float(z)))
    pts.append([SPAN, z + tilt * SPAN])
    v = np.array(pts)
    return v, {"base": float(base), "slope": float(tilt), "levels": levels,
               "edges": [(float(a), float(b)) for a, b in edges]}


def nominal(kind, rng, **kw):
    """The nominal outline of a shape and its own truth parameters.

    Parameters
    ----------
    kind : str
        One of :data:`SHAPES`.
    rng : numpy.random.Generator
    **kw
        ``corner``: ``bend_deg``, ``convex``, ``fraction`` (share of the field left of the vertex).

    Returns
    -------
    vertices : (K, 2) float
    params : dict
    """
    if kind in ("flat", "incline"):
        return _line(rng, steep=kind == "incline")
    if kind == "crown":
        return _crown(rng)
    if kind == "arc":
        return _arc(rng)
    if kind == "corner":
        return _corner(rng, **kw)
    if kind in MULTI_LEVEL:
        return _levels(rng, kind)
    raise ValueError(f"unknown shape {kind!r}; known: {', '.join(SHAPES)}")


# --------------------------------------------------------------------------- burrs
BURR_FORMS = ("rolled", "ragged", "sawtooth", "cluster", "vertex")


def _rolled(h, w, rng):
    """A lip that rises, curls over toward +u and hangs: an overhang the laser cannot see under.

    (u, v) outline in the foot frame (u along the surface, v along the air-side normal), from
    the root at u = 0 to where the surface resumes under the curl.
    """
    tip = rng.uniform(0.35, 0.6)
    t = np.linspace(0.0, np.pi, 24)
    top = np.column_stack((0.25 * w + 0.55 * w * (1 - np.cos(t)) / 2, h * (0.55 + 0.45 * np.sin(t))))
    curl = [[0.0, 0.0], [0.08 * w, 0.6 * h], *top.tolist(),
            [0.85 * w, tip * h], [0.7 * w, 0.8 * tip * h], [0.45 * w, 0.25 * h], [0.4 * w, 0.0]]
    return np.array(curl)


def _ragged(h, w, rng):
    """Flash: a thin fin whose top is torn into 2-5 teeth of uneven height."""
    teeth = int(rng.integers(2, 6))
    u = np.linspace(0.15 * w, 0.85 * w, 2 * teeth + 1)
    v = np.empty_like(u)
    v[0::2] = h * rng.uniform(0.45, 0.75, teeth + 1)
    v[1::2] = h * rng.uniform(0.7, 1.0, teeth)
    v[1 + 2 * int(rng.integers(teeth))] = h        # the tallest tooth is the burr's height
    return np.vstack(([0.0, 0.0], np.column_stack((u, v)), [w, 0.0]))


def _sawtooth(h, w, rng):
    """A steep face on one side, a long shallow ramp on the other (a cutting burr)."""
    peak = rng.uniform(0.08, 0.25) if rng.random() < 0.5 else rng.uniform(0.75, 0.92)
    u = np.linspace(0.0, w, 41)
    v = np.where(u <= peak * w, h * (u / (peak * w)) ** 0.7,
                 h * ((w - u) / ((1 - peak) * w)) ** 1.6)
    return np.column_stack((u, v))


def burr_piece(form, height, width, rng):
    """(P, 2) outline of a burr in its foot frame ``(u, v)``, from u = 0 to its last foot."""
    if form == "rolled":
        return _rolled(height, width, rng)
    if form == "ragged":
        return _ragged(height, width, rng)
    if form == "sawtooth":
        return _sawtooth(height, width, rng)
    raise ValueError(f"unknown burr form {form!r}")


def _splice(vertices, labels, before, piece, after, label):
    """Replace the vertices between the prefix ``before`` and the suffix ``after`` (bool masks)
    by ``piece``; the joins get label 0, the piece's own segments ``label``."""
    n_b, n_a = int(before.sum()), int(after.sum())
    new_v = np.vstack((vertices[before], piece, vertices[after]))
    new_l = np.concatenate((labels[:max(n_b - 1, 0)], np.zeros(min(n_b, 1), int),
                            np.full(len(piece) - 1, label, int), np.zeros(min(n_a, 1), int),
                            labels[len(labels) - max(n_a - 1, 0):]))
    return new_v, new_l


def insert_piece(vertices, labels, s0, piece, label):
    """Write a burr outline into a polyline at arc length ``s0``.

    The nominal part between the piece's two feet (arc length ``s0`` and ``s0 + u_end``) is
    replaced; the piece's ``(u, v)`` coordinates are mapped through the foot frame of the
    outline (foot at arc length ``s0 + u``, ``v`` along the air-side normal there), so a burr on
    a curve follows the surface.

    Returns
    -------
    vertices : (K', 2) float
    labels : (K' - 1,) int
    """
    s = arclength(vertices)
    u_end = float(piece[-1, 0])
    tang = np.diff(vertices, axis=0)
    tang /= np.hypot(tang[:, 0], tang[:, 1])[:, None]
    seg = np.clip(np.searchsorted(s, s0 + piece[:, 0], side="right") - 1, 0, len(tang) - 1)
    foot = np.column_stack((np.interp(s0 + piece[:, 0], s, vertices[:, 0]),
                            np.interp(s0 + piece[:, 0], s, vertices[:, 1])))
    normal = np.column_stack((-tang[seg, 1], tang[seg, 0]))
    mapped = foot + piece[:, 1:2] * normal
    return _splice(vertices, labels, s < s0, mapped, s > s0 + u_end, label)


def vertex_bead(vertices, labels, k_vertex, height, width, label, convex):
    """A bead of material sitting on the corner vertex ``vertices[k_vertex]``.

    On a convex edge the bead follows both faces (each displaced along its own normal) and is
    closed over the vertex by an arc of radius ``height``; on a concave one it fills the bottom
    of the V along the bisector.
    """
    v = vertices[k_vertex]
    t1 = v - vertices[k_vertex - 1]
    t2 = vertices[k_vertex + 1] - v
    t1, t2 = t1 / np.hypot(*t1), t2 / np.hypot(*t2)
    n1, n2 = np.array([-t1[1], t1[0]]), np.array([-t2[1], t2[0]])
    half = 0.5 * width
    u = np.linspace(0.0, 1.0, 16)
    prof = np.sin(0.5 * np.pi * u) ** 1.5         # rises from the feet to the top at the vertex
    left = v - (half * (1 - u))[:, None] * t1
    right = v + (half * u)[:, None] * t2
    if convex:
        a1, a2 = np.arctan2(n1[1], n1[0]), np.arctan2(n2[1], n2[0])
        arc_a = np.linspace(a1, a1 + np.angle(np.exp(1j * (a2 - a1))), 9)
        cap = v + height * np.column_stack((np.cos(arc_a), np.sin(arc_a)))
        piece = np.vstack((left + (height * prof)[:, None] * n1, cap[1:-1],
                           right + (height * prof[::-1])[:, None] * n2))
    else:
        b = n1 + n2
        b /= np.hypot(*b)
        piece = np.vstack((left + (height * prof)[:, None] * b,
                           right[1:] + (height * prof[::-1][1:])[:, None] * b))
    s = arclength(vertices)
    return _splice(vertices, labels, s < s[k_vertex] - half, piece, s > s[k_vertex] + half, label)


def densify(vertices, step=STEP):
    """The polyline with every segment longer than ``step`` cut into equal pieces (corners kept)."""
    e = np.diff(vertices, axis=0)
    n = np.maximum(1, np.ceil(np.hypot(e[:, 0], e[:, 1]) / step).astype(int))
    t = np.concatenate([np.arange(k) / k for k in n])
    start = np.repeat(np.arange(len(e)), n)
    return np.vstack((vertices[start] + t[:, None] * e[start], vertices[-1:]))
