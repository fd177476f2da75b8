"""A second, independent world of laser-line profiles with their truth (issue 13, req. 7).

"Your own generator is not the world": :mod:`deburr_lab.sim.synthetic` samples x uniformly, adds
white Gaussian z noise of one sigma per profile and displaces points along the normal to plant
triangle/round/flash burrs. This world does none of that. A section outline (with its burrs as
real material, overhangs included) is ray cast by a Keyence LJ-X8080-like head
(:mod:`tests.world.optics`: 3,200 rays of a fan evenly spaced in angle, field 30-39 mm widening
with depth, a camera that must see the spot), then measured with this world's errors
(:mod:`tests.world.noise`): range noise along the ray whose size depends on the incidence and on
shiny bands, AR(1)-correlated, quantised in z; speckle outliers; spikes above and multipath ghosts
below the surface; dropouts where the camera is shadowed, at grazing incidence, out of range,
on dark spots and (if asked) at a corner's vertex.

It imports nothing from deburr_lab (``tests/world/test_generator.py`` checks that).

Examples
--------
>>> from tests.world import make_profile
>>> p = make_profile("corner", burrs=2, rng=3)
>>> p.x.shape, p.shape, len(p.burr_segments) >= 2
((3200,), 'corner', True)
>>> bool((p.burr & ~p.valid).any())
False
"""
from dataclasses import dataclass, field

import numpy as np

from tests.world import noise as N
from tests.world import optics, shapes

__all__ = ["WorldProfile", "WorldScan", "make_profile", "make_scan", "SIGMA_RANGE",
           "default_model"]

#: Per-profile base noise along the normal, mm: matte to shiny cast metal (issue 13).
SIGMA_RANGE = (0.002, 0.010)
# z quantisation steps of the head's output, mm (one per profile, drawn from these).
QUANTA = (0.0005, 0.001, 0.002)
# Fewest outline rows between two above-surface artefacts (spikes, speckle): a burr needs a
# chain of several points above epsilon, two artefacts side by side would plant one.
ARTEFACT_GAP = 8
_CLUTTER_RUN = (15, 200)
_DARK_RUN = (5, 60)


@dataclass(frozen=True, repr=False)
class WorldProfile:
    """One measured profile and everything true about it.

    Attributes
    ----------
    x, z : (M,) float64
        Measured points, mm (z NaN at dropouts; x there is the ray's x at z = 0).
    valid : (M,) bool
    shape : str
        One of :data:`tests.world.shapes.SHAPES`.
    params : dict
        The shape's truth in its own parameters (``corner``: ``xv, zv, bend_deg, convex``, ...).
    family : str or None
        The deburr_lab family the nominal surface is exactly (None for multi-level shapes).
    nominal : tests.world.optics.Outline
        The nominal surface; ``nominal.signed_distance(points)`` is positive in the air.
    outline : (K, 2) float64
        The measured surface as built (nominal plus burr material), air on the left.
    burr, clutter, spike, speckle : (M,) bool
        Disjoint masks of valid points: on burr material, multipath ghosts below the surface,
        spikes above it, speckle outliers (either sign).
    dropout : (M,) bool
        ``~valid``; ``dropout_reason`` (M,) str names why (``""`` where valid).
    sigma : (M,) float64
        Standard deviation of the noise along the surface normal at each point, mm (NaN at
        dropouts); ``sigma0`` the profile's base value.
    height : (M,) float64
        Signed distance of the noise-free hit point to the nominal surface, mm (> 0 on burrs).
    distance : (M,) float64
        Signed distance of the measured point to the nominal surface, mm.
    burr_segments : tuple of dict
        One per burr: ``x_start, x_end`` (extent of its material along x), ``height_mm`` (its
        highest point above the nominal), ``form``, ``group`` (burrs of one cluster share it),
        ``at_vertex``, ``n_visible`` (valid points on it more than 4 local sigmas high),
        ``sigma_mm`` (median local sigma over it).
    head : tests.world.optics.Head
    sensor : (2,) float64
        The fan's apex (the side of the part the sensor is on).
    phi, quantum : float
        AR(1) coefficient and z quantisation step of this profile.
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    shape: str
    params: dict
    family: object
    nominal: object
    outline: np.ndarray
    burr: np.ndarray
    clutter: np.ndarray
    spike: np.ndarray
    speckle: np.ndarray
    dropout_reason: np.ndarray
    sigma: np.ndarray
    height: np.ndarray
    distance: np.ndarray
    burr_segments: tuple
    sigma0: float
    head: object
    sensor: np.ndarray
    phi: float
    quantum: float
    bands: tuple = field(default=())

    def __post_init__(self):
        for name in ("x", "z", "valid", "outline", "burr", "clutter", "spike", "speckle",
                     "dropout_reason", "sigma", "height", "distance", "sensor"):
            arr = np.array(getattr(self, name), copy=True)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def dropout(self):
        return ~self.valid

    @property
    def outlier(self):
        """(M,) bool: burr | clutter | spike | speckle."""
        return self.burr | self.clutter | self.spike | self.speckle

    @property
    def points(self):
        """(K, 2) valid ``(x, z)`` points."""
        return np.column_stack((self.x[self.valid], self.z[self.valid]))

    def true_curve(self, x_lo=None, x_hi=None):
        """(K, 2) vertices of the nominal surface between x_lo and x_hi (default: the valid x)."""
        v = self.nominal.vertices
        lo = np.nanmin(self.x[self.valid]) if x_lo is None else x_lo
        hi = np.nanmax(self.x[self.valid]) if x_hi is None else x_hi
        return v[(v[:, 0] >= lo) & (v[:, 0] <= hi)]

    def __repr__(self):
        return (f"WorldProfile(shape={self.shape!r}, n_points={self.x.size}, "
                f"valid={int(self.valid.sum())}, sigma0={self.sigma0 * 1e3:.1f} um, "
                f"burrs={len(self.burr_segments)}, outliers={int(self.outlier.sum())})")


def default_model(profile):
    """The deburr_lab model name that should describe ``profile`` (multi-level: ``"line"``)."""
    return profile.family or "line"


# --------------------------------------------------------------------------- burrs
def _burr_sites(rng, n, s_lo, s_hi, widths, avoid=(), margin=0.6):
    """Arc-length starts of ``n`` non-overlapping pieces of the given widths in [s_lo, s_hi]."""
    taken = [(a - margin, b + margin) for a, b in avoid]
    out = []
    for w in widths[:n]:
        for _ in range(200):
            s0 = rng.uniform(s_lo + margin, s_hi - margin - w)
            if all(s0 + w < a - margin or s0 > b + margin for a, b in taken):
                taken.append((s0, s0 + w))
                out.append(s0)
                break
    return out


def _plant_burrs(rng, vertices, params, shape, count, forms, height, width, vertex_burr,
                 visible):
    """Burr material written into the nominal outline; returns (vertices, labels, specs)."""
    labels = np.zeros(len(vertices) - 1, int)
    specs, label = [], 0
    s = shapes.arclength(vertices)
    s_lo, s_hi = visible
    avoid = []
    k_vertex = None
    if shape == "corner":
        k_vertex = int(np.argmin(np.hypot(vertices[:, 0] - params["xv"],
                                          vertices[:, 1] - params["zv"])))
        avoid.append((s[k_vertex] - 0.5, s[k_vertex] + 0.5))
    if vertex_burr and k_vertex is not None:
        label += 1
        h, w = rng.uniform(*height), rng.uniform(0.3, 1.2)
        vertices, labels = shapes.vertex_bead(vertices, labels, k_vertex, h, w, label,
                                              params["convex"])
        specs.append({"label": label, "form": "vertex", "group": label, "at_vertex": True})
        s = shapes.arclength(vertices)
        sv = s[int(np.argmin(np.hypot(vertices[:, 0] - params["xv"],
                                      vertices[:, 1] - params["zv"])))]
        avoid = [(sv - 0.5 * w - 0.5, sv + 0.5 * w + 0.5)]
    plan = []
    for _ in range(int(count)):
        form = str(rng.choice(forms))
        if form == "cluster":
            k = int(rng.integers(2, 5))
            parts = [(str(rng.choice(("ragged", "sawtooth"))), rng.uniform(0.12, 0.35))
                     for _ in range(k)]
            gaps = rng.uniform(0.08, 0.3, k - 1)
            plan.append(("cluster", parts, gaps))
        else:
            plan.append((form, [(form, rng.uniform(*width))], np.zeros(0)))
    widths = [sum(w for _, w in parts) + gaps.sum() for _, parts, gaps in plan]
    starts = _burr_sites(rng, len(plan), s_lo, s_hi, widths, avoid)
    # insert from the right so the arc lengths of the sites still to come stay valid
    for (kind, parts, gaps), s0 in sorted(zip(plan, starts), key=lambda t: -t[1]):
        group = label + 1
        offsets = np.r_[0.0, np.cumsum([w for _, w in parts[:-1]] + gaps)]
        for (form, w), off in reversed(list(zip(parts, offsets))):
            label += 1
            h = rng.uniform(*height) * (0.5 if kind == "cluster" else 1.0)
            piece = shapes.burr_piece(form, h, w, rng)
            vertices, labels = shapes.insert_piece(vertices, labels, s0 + off, piece, label)
            specs.append({"label": label, "form": form if kind != "cluster" else "cluster:" + form,
                          "group": group, "at_vertex": False})
    return vertices, labels, specs


# --------------------------------------------------------------------------- sensing
def _incidence(direction, normal):
    """Angle between the reversed ray and the air-side normal, radians (> pi/2: back face)."""
    c = -(direction * normal).sum(-1)
    return np.arccos(np.clip(c, -1.0, 1.0))


def _sense(head, outline):
    """Cast the fan and check the camera: hit points, segment index, incidence, reasons."""
    angles = head.ray_angles()
    apex = head.apex
    hit, seg = optics.cast(apex, angles, outline.vertices)
    direction = np.column_stack((np.sin(angles), -np.cos(angles)))
    reason = np.full(angles.size, "", dtype="<U8")
    reason[seg < 0] = "miss"
    ok = seg >= 0
    normal = np.zeros_like(hit)
    normal[ok] = outline.normals[seg[ok]]
    inc = np.full(angles.size, np.pi / 2)
    inc[ok] = _incidence(direction[ok], normal[ok])
    reason[ok & ~head.in_range(hit[:, 1])] = "range"
    reason[ok & (reason == "") & (inc > np.deg2rad(head.max_incidence_deg))] = "grazing"
    # the camera must see the spot: first hit along the line camera -> spot is the spot itself
    cam = head.camera
    look = ok & (reason == "")
    to_spot = hit[look] - cam
    dist = np.hypot(to_spot[:, 0], to_spot[:, 1])
    cam_angles = np.arctan2(to_spot[:, 0], -to_spot[:, 1])
    t_cam, _, _ = optics.first_hits(cam, cam_angles, outline.vertices)
    view = _incidence(to_spot / dist[:, None], normal[look])
    blocked = (t_cam < dist - 1e-7) | (view > np.deg2rad(88.0))
    idx = np.flatnonzero(look)
    reason[idx[blocked]] = "shadow"
    return angles, direction, hit, seg, inc, reason


def _dark_and_vertex(rng, reason, dark_runs, vertex_rows):
    free = reason == ""
    for idx in N.runs(free.copy(), rng.integers(*_DARK_RUN, size=int(dark_runs)), rng):
        reason[idx[reason[idx] == ""]] = "dark"
    if vertex_rows is not None:
        reason[vertex_rows[reason[vertex_rows] == ""]] = "vertex"
    return reason


def _artefacts(rng, free, n_spikes, n_speckle, clutter_fraction):
    """Rows of spikes (runs of 1-3), speckle (single) and clutter (runs) on free rows."""
    spikes = N.runs(free, rng.integers(1, 4, size=int(n_spikes)), rng, gap=ARTEFACT_GAP)
    speckle = N.isolated(free, n_speckle, rng, gap=ARTEFACT_GAP)
    budget = int(round(clutter_fraction * free.size))
    lengths = []
    while budget > 0:
        k = int(min(budget, rng.integers(*_CLUTTER_RUN)))
        lengths.append(max(k, 5))
        budget -= k
    clutter = N.runs(free, lengths, rng, gap=2)
    return spikes, speckle, clutter


def _measure(rng, head, angles, direction, hit, valid, inc, sigma_r, phi, quantum, parts):
    """Noisy range along each ray, ghosts and spikes, quantised z; returns (x, z) and masks."""
    spikes, speckle, clutter = parts
    m = angles.size
    cos_inc = np.maximum(np.cos(inc), 0.05)
    rng_noise = sigma_r * N.ar1(m, phi, rng)    # along the ray, toward the head when positive
    mask = {k: np.zeros(m, bool) for k in ("spike", "speckle", "clutter")}
    for idx in speckle:
        rng_noise[idx] += rng.choice([-1, 1]) * rng.uniform(6.0, 25.0) * sigma_r[idx]
        mask["speckle"][idx] = True
    for idx in spikes:
        rng_noise[idx] += rng.uniform(0.05, 1.5, idx.size)
        mask["spike"][idx] = True
    for idx in clutter:
        # a multipath ghost: the camera sees a reflection that seems to lie beyond the surface,
        # 0.15-3 mm down along a smooth track that leans and bends a little across the run
        u = hit[idx, 0] - hit[idx, 0].mean()
        depth = rng.uniform(0.15, 3.0) + rng.uniform(-0.4, 0.4) * u + rng.uniform(-0.3, 0.3) * u * u
        rng_noise[idx] -= np.clip(depth, 0.1, 4.0) / cos_inc[idx]
        mask["clutter"][idx] = True
    pts = hit + rng_noise[:, None] * (-direction)
    z = np.round(pts[:, 1] / quantum) * quantum
    # the head computes x from the ray and the (quantised) height
    x = head.apex[0] + (head.apex[1] - z) * np.tan(angles)
    x_ref = head.apex[0] + head.apex[1] * np.tan(angles)
    x = np.where(valid, x, x_ref)
    z = np.where(valid, z, np.nan)
    return x, z, mask


#: Smallest share of the in-range hits on each face of a corner (issue 13: faces >= 15 %).
MIN_FACE_SHARE = 0.15


def _face_shares(head, vertices, params):
    """Shares of the measured (hit, in range, seen by the camera) points left and right of a
    corner's vertex."""
    _, _, hit, _, _, reason = _sense(head, optics.Outline(shapes.densify(np.asarray(vertices))))
    ok = reason == ""
    if not ok.any():
        return 0.0, 0.0
    left = float(np.mean(hit[ok, 0] < params["xv"]))
    return left, 1.0 - left


def _draw_nominal(rng, head, shape, **shape_kw):
    """A nominal outline; a corner is redrawn until each face holds MIN_FACE_SHARE of the hits
    (its vertex position, and the tilt when the bend is given)."""
    for _ in range(100):
        vertices, params = shapes.nominal(shape, rng, **shape_kw)
        if shape != "corner" or min(_face_shares(head, vertices, params)) >= MIN_FACE_SHARE:
            return vertices, params
        shape_kw = {k: v for k, v in shape_kw.items() if k != "fraction"}
    raise ValueError(f"no corner with faces >= {MIN_FACE_SHARE:.0%} of the field for {shape_kw}")


def _visible_span(head, outline):
    """Arc-length range of the nominal outline that the head sees (hit, in range)."""
    angles = head.ray_angles()
    t, seg, s = optics.first_hits(head.apex, angles, outline.vertices)
    hit = head.apex + t[:, None] * np.column_stack((np.sin(angles), -np.cos(angles)))
    ok = (seg >= 0) & head.in_range(np.where(np.isfinite(hit[:, 1]), hit[:, 1], np.inf))
    arc = shapes.arclength(outline.vertices)
    pos = arc[seg[ok]] + s[ok] * np.diff(arc)[seg[ok]]
    return float(pos.min()), float(pos.max())


def _burr_truth(specs, outline, nominal, labels_at, valid, height, sigma):
    segs = []
    lab = outline.labels
    for spec in specs:
        piece = outline.vertices[np.unique(np.r_[np.flatnonzero(lab == spec["label"]),
                                                 np.flatnonzero(lab == spec["label"]) + 1])]
        hts = nominal.signed_distance(piece)
        on = valid & (labels_at == spec["label"])
        loc = sigma[on] if on.any() else np.array([np.nan])
        segs.append({"x_start": float(piece[:, 0].min()), "x_end": float(piece[:, 0].max()),
                     "height_mm": float(hts.max()), "form": spec["form"],
                     "group": int(spec["group"]), "at_vertex": bool(spec["at_vertex"]),
                     "n_visible": int(np.count_nonzero(on & (height > 4 * sigma))),
                     "sigma_mm": float(np.nanmedian(loc)) if on.any() else float("nan")})
    return tuple(sorted(segs, key=lambda d: d["x_start"]))


def make_profile(shape="flat", *, sigma0=None, burrs=0, burr_forms=("rolled", "ragged",
                 "sawtooth", "cluster"), burr_height=(0.04, 0.4), burr_width=(0.2, 1.0),
                 vertex_burr=False, vertex_dropout=False, clutter_fraction=None, spikes=None,
                 speckle=None, dark_runs=None, shiny=None, ramp=None, phi=None, quantum=None,
                 head=optics.LJX8080_HEAD, nominal=None, rng=None, **shape_kw):
    """One profile of this world with its truth.

    Parameters
    ----------
    shape : str
        ``flat``, ``incline``, ``crown``, ``arc``, ``corner``, ``step``, ``plate``, ``rib``.
    sigma0 : float, optional
        Base noise along the normal, mm (default: uniform in :data:`SIGMA_RANGE`).
    burrs : int
        Burrs (a cluster counts once) of the forms ``burr_forms`` (``rolled``, ``ragged``,
        ``sawtooth``, ``cluster``), heights uniform in ``burr_height`` (a cluster's halved),
        widths in ``burr_width`` mm, placed on the part of the surface the head sees.
    vertex_burr, vertex_dropout : bool
        ``corner`` only: a bead on the vertex; a dropout run of 0.1-1 mm over the vertex.
    clutter_fraction : float, optional
        Share of the rows replaced by multipath ghosts below the surface (default 0-15 %).
    spikes, speckle, dark_runs : int, optional
        Spike runs (1-3 points above the surface), speckle outliers, dark dropout runs.
    shiny : int, optional
        Shiny bands (3-5x noise) on the profile (default: 0, 1 or 2 at random).
    ramp, phi, quantum : float, optional
        Reflectance trend end to end, AR(1) coefficient, z step (mm).
    head : tests.world.optics.Head
    nominal : (vertices, params), optional
        A given nominal outline (what :func:`make_scan` passes); drawn from ``shape`` if None.
    rng : {numpy.random.Generator, int}, optional
    **shape_kw
        ``corner``: ``bend_deg``, ``convex``, ``fraction``.

    Returns
    -------
    WorldProfile
    """
    rng = np.random.default_rng(rng)
    if shape not in shapes.SHAPES:
        raise ValueError(f"unknown shape {shape!r}; known: {', '.join(shapes.SHAPES)}")
    if nominal is None:
        nominal = _draw_nominal(rng, head, shape, **shape_kw)
    vertices, params = nominal
    vertices = shapes.densify(np.asarray(vertices, float))
    nominal_outline = optics.Outline(vertices)
    sigma0 = float(rng.uniform(*SIGMA_RANGE) if sigma0 is None else sigma0)
    clutter_fraction = rng.uniform(0.0, 0.15) if clutter_fraction is None else clutter_fraction
    spikes = int(rng.integers(0, 6)) if spikes is None else int(spikes)
    speckle = int(rng.integers(0, 25)) if speckle is None else int(speckle)
    dark_runs = int(rng.integers(0, 4)) if dark_runs is None else int(dark_runs)
    phi = float(rng.uniform(0.2, 0.6) if phi is None else phi)
    quantum = float(rng.choice(QUANTA) if quantum is None else quantum)
    ramp = float(rng.uniform(-0.4, 0.4) if ramp is None else ramp)
    n_bands = int(rng.integers(0, 3)) if shiny is None else int(shiny)

    visible = _visible_span(head, nominal_outline)
    built, labels, specs = _plant_burrs(rng, vertices, params, shape, burrs, burr_forms,
                                        burr_height, burr_width, vertex_burr, visible)
    outline = optics.Outline(built, labels)
    angles, direction, hit, seg, inc, reason = _sense(head, outline)
    labels_at = np.where(seg >= 0, outline.labels[np.clip(seg, 0, None)], 0)
    vertex_rows = None
    if vertex_dropout and shape == "corner":
        d = np.hypot(hit[:, 0] - params["xv"], hit[:, 1] - params["zv"])
        vertex_rows = np.flatnonzero(d < rng.uniform(0.05, 0.5))
    reason = _dark_and_vertex(rng, reason, dark_runs, vertex_rows)
    valid = reason == ""
    height = np.where(valid, nominal_outline.signed_distance(np.where(valid[:, None], hit, 0.0)),
                      np.nan)
    burr = valid & (labels_at > 0) & (height > 0)
    xs = hit[:, 0][valid]
    bands = N.draw_bands(rng, n_bands, float(xs.min()), float(xs.max())) if xs.size else []
    sigma_r = np.where(valid, N.range_sigma(sigma0, np.where(valid, hit[:, 0], 0.0), inc, bands,
                                            ramp), 0.0)
    sigma_n = np.where(valid, sigma_r * np.cos(inc), np.nan)
    free = valid & ~burr
    parts = _artefacts(rng, free, spikes, speckle, clutter_fraction)
    x, z, mask = _measure(rng, head, angles, direction, hit, valid, inc, sigma_r, phi, quantum,
                          parts)
    distance = nominal_outline.signed_distance(np.column_stack((x, z)))
    return WorldProfile(
        x=x, z=z, valid=valid, shape=shape, params=params, family=shapes.FAMILY_HINT[shape],
        nominal=nominal_outline, outline=outline.vertices, burr=burr, clutter=mask["clutter"],
        spike=mask["spike"], speckle=mask["speckle"], dropout_reason=reason,
        sigma=np.where(valid, np.sqrt(sigma_n**2 + quantum**2 / 12.0), np.nan), height=height,
        distance=distance,
        burr_segments=_burr_truth(specs, outline, nominal_outline, labels_at, valid, height,
                                  sigma_n),
        sigma0=sigma0, head=head, sensor=head.apex.copy(), phi=phi, quantum=quantum,
        bands=tuple(bands))


# --------------------------------------------------------------------------- scans
@dataclass(frozen=True, repr=False)
class WorldScan:
    """Consecutive profiles of one part (1 mm pitch) and their truth.

    Attributes
    ----------
    x, z : (N, M) float64
        z NaN at dropouts.
    valid : (N, M) bool
    y : (N,) float64
    profiles : tuple of WorldProfile
    sigma0 : (N,) float64
        Base noise of each profile, mm.
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    y: np.ndarray
    profiles: tuple
    sigma0: np.ndarray

    def __len__(self):
        return len(self.profiles)

    def write_npz(self, path):
        """An NPZ of ``x, z (N, M)``, ``y (N,)`` (what ``deburr_lab.io.read_scan`` reads)."""
        np.savez(path, x=self.x, z=self.z, y=self.y)
        return path

    def __repr__(self):
        return (f"WorldScan({len(self)} profiles of {self.x.shape[1]} points, sigma0 "
                f"{self.sigma0.min() * 1e3:.1f}-{self.sigma0.max() * 1e3:.1f} um)")


def _sigma_blocks(rng, n, lo, hi):
    """Per-profile base noise: blocks of 2-8 profiles at a level drawn log-uniformly in [lo, hi]
    (matte and shiny areas of a casting pass under the head in turn)."""
    out = np.empty(n)
    i = 0
    while i < n:
        k = int(rng.integers(2, 9))
        out[i:i + k] = np.exp(rng.uniform(np.log(lo), np.log(hi)))
        i += k
    return out


def _moved(vertices, params, dz, dtheta):
    """The outline turned by dtheta about the origin and raised by dz (a part's slow drift)."""
    c, s = np.cos(dtheta), np.sin(dtheta)
    v = vertices @ np.array([[c, s], [-s, c]]) + [0.0, dz]
    p = dict(params)
    if "xv" in p:
        p["xv"], p["zv"] = (float(c * p["xv"] - s * p["zv"]), float(s * p["xv"] + c * p["zv"] + dz))
    p["drift"] = (float(dz), float(dtheta))
    return v, p


def make_scan(shape="flat", n_profiles=50, *, sigma_range=SIGMA_RANGE, drift=0.01, rng=None,
              head=optics.LJX8080_HEAD, **profile_kw):
    """Profiles of one part whose noise changes from profile to profile (and along each).

    Parameters
    ----------
    shape : str
    n_profiles : int
    sigma_range : (2,) float
        Range of the per-profile base noise, mm (blocks of 2-8 profiles per level).
    drift : float
        Random-walk step of the part's height (mm) and tilt (drift/10 rad) per profile.
    rng : {numpy.random.Generator, int}, optional
    **profile_kw
        Passed to :func:`make_profile` (``burrs``, ``shiny``, ``clutter_fraction`` ...).

    Returns
    -------
    WorldScan
    """
    rng = np.random.default_rng(rng)
    vertices, params = _draw_nominal(rng, head, shape, **{k: profile_kw.pop(k) for k in
                                                          ("bend_deg", "convex", "fraction")
                                                          if k in profile_kw})
    sig = _sigma_blocks(rng, int(n_profiles), *sigma_range)
    dz = np.cumsum(rng.normal(0.0, drift, int(n_profiles)))
    dth = np.cumsum(rng.normal(0.0, 0.1 * drift, int(n_profiles)))
    seeds = rng.integers(0, 2**63 - 1, size=int(n_profiles))
    profiles = tuple(make_profile(shape, sigma0=float(sig[i]), head=head,
                                  nominal=_moved(vertices, params, dz[i], dth[i]),
                                  rng=int(seeds[i]), **profile_kw)
                     for i in range(int(n_profiles)))
    return WorldScan(x=np.stack([p.x for p in profiles]), z=np.stack([p.z for p in profiles]),
                     valid=np.stack([p.valid for p in profiles]),
                     y=np.arange(len(profiles), dtype=float), profiles=profiles, sigma0=sig)
