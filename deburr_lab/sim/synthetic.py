"""Seeded synthetic laser-line profiles with known truth (LJ-X8080-like by default).

Every profile is the sensor-facing (upper, +z) boundary of a part, sampled uniformly in x, with
Gaussian noise on z, and optionally planted burrs (displaced along the true normal toward the
sensor), sub-surface clutter (multipath ghosts below the surface), isolated spikes and dropouts.
The truth (family, parameters with the names of docs/design.md, masks, burr segments) travels
with the points so tests and benchmarks score against known answers.

The points are generated with plain numpy formulas; :mod:`deburr_lab.models` is only used by
:meth:`SyntheticProfile.truth_model`.

Examples
--------
>>> from deburr_lab.sim.synthetic import make_profile
>>> p = make_profile("circle", burrs=2, rng=1)
>>> p.x.shape, len(p.burr_segments), bool(p.burr.any())
((3200,), 2, True)
"""
from dataclasses import dataclass

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.scan import Scan
from deburr_lab.models import MODELS, get_model

__all__ = ["LJX8080", "FAMILIES", "SyntheticProfile", "make_profile", "random_params",
           "make_sweep", "to_scan", "true_z", "true_normal"]

# Keyence LJ-X8080: 3,200 points per line over 30-39 mm; repeatability 0.5 um but real profile
# noise on machined/cast metal is 2-10 um, so the preset uses 5 um.
LJX8080 = dict(n_points=3200, width=32.0, noise=0.005)

#: The families the generator plants: every model of the registry (deburr_lab.models.MODELS).
FAMILIES = tuple(MODELS)

_BURR_MARGIN = 1.0        # mm kept free between burrs and from the profile ends (task spec)
_VERTEX_CLEARANCE = 0.5   # mm: random burrs keep off a corner's vertex (normal jumps there)
_SPIKE_GAP = 3            # points of clean surface on each side of a spike ("isolated")
_RUN_GAP = 2              # points between clutter runs / dropouts and any other outlier
_SENSOR_STANDOFF = 73.0   # mm above the highest true point (LJ-X8080 reference distance)


@dataclass(frozen=True, repr=False)
class SyntheticProfile:
    """A synthetic profile and its truth.

    Attributes
    ----------
    x, z : (M,) float64
        Measured points, mm; z is NaN at dropouts.
    valid : (M,) bool
    family : str
        Truth model name (``"line"``, ``"poly1"``..``"poly6"``, ``"circle"``, ``"ellipse"``,
        ``"superellipse"``, ``"corner"``).
    params : dict
        Truth parameters, named as in docs/design.md for ``family``.
    burr, spike, clutter : (M,) bool
        Disjoint masks of the planted outliers (only on valid points).
    burr_segments : tuple of dict
        One dict per planted burr: ``x_start``, ``x_end`` (mm, along x), ``height_mm`` (max
        displacement of a sampled point), ``area_mm2`` (trapezoid integral of the displacement over
        the sampled x), plus ``x``, ``width``, ``shape``, ``nominal_height_mm``.
    noise : float
        Standard deviation of the z noise, mm.
    sensor : (2,) float64
        Sensor position ``(x, z)`` in profile coordinates (above the part).
    displacement : (M,) float64
        Planted burr displacement along the true normal, mm (0 off the burrs).
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    family: str
    params: dict
    burr: np.ndarray
    spike: np.ndarray
    clutter: np.ndarray
    burr_segments: tuple
    noise: float
    sensor: np.ndarray
    displacement: np.ndarray

    def __post_init__(self):
        for name in ("x", "z", "valid", "burr", "spike", "clutter", "sensor", "displacement"):
            arr = np.array(getattr(self, name), copy=True)
            arr.flags.writeable = False
            object.__setattr__(self, name, arr)

    @property
    def points(self):
        """(K, 2) float64 valid ``(x, z)`` points."""
        return np.column_stack((self.x[self.valid], self.z[self.valid]))

    @property
    def outlier(self):
        """(M,) bool: burr | spike | clutter."""
        return self.burr | self.spike | self.clutter

    @property
    def x_range(self):
        """(x_min, x_max) of the sampling grid, mm (burrs never touch the ends)."""
        return float(self.x[0]), float(self.x[-1])

    def truth_model(self):
        """The truth as a :mod:`deburr_lab.models` curve model."""

        return get_model(self.family).from_params(**self.params)

    def true_curve(self, n=2000):
        """(n, 2) dense points of the true boundary over the x-range (corner: vertex included)."""
        lo, hi = self.x_range
        x = np.linspace(lo, hi, n)
        if self.family == "corner" and lo < self.params["xc"] < hi:
            x[np.argmin(np.abs(x - self.params["xc"]))] = self.params["xc"]
        return np.column_stack((x, true_z(self.family, self.params, x)))

    def __repr__(self):
        return (f"SyntheticProfile(family={self.family!r}, n_points={self.x.size}, "
                f"noise={self.noise:g}, burrs={len(self.burr_segments)}, "
                f"outliers={int(self.outlier.sum())}, dropouts={int((~self.valid).sum())})")


# --------------------------------------------------------------------------- truth geometry

def _poly_coeffs(params):
    n = 0
    while f"a{n + 1}" in params:
        n += 1
    return np.array([params[f"a{k}"] for k in range(n + 1)], dtype=float)


def _implicit_upper(params, x, p):
    """Upper boundary z(x) and outward normals of a rotated (super)ellipse, by bisection.

    ``|u/a|**p + |v/b|**p = 1``; along a vertical line that function of z is convex, so the upper
    root is bracketed by a point inside (the chord midpoint from a dense parametric sample) and a
    point above the sampled boundary.
    """
    xc, zc, a, b, th = (float(params[k]) for k in ("xc", "zc", "a", "b", "theta"))
    c, s = np.cos(th), np.sin(th)

    def f_and_grad(xx, zz):
        dx, dz = xx - xc, zz - zc
        u, v = dx * c + dz * s, -dx * s + dz * c
        fu, fv = np.abs(u / a), np.abs(v / b)
        val = fu ** p + fv ** p - 1.0
        gu = p / a * fu ** (p - 1) * np.sign(u)
        gv = p / b * fv ** (p - 1) * np.sign(v)
        return val, gu * c - gv * s, gu * s + gv * c

    t = np.linspace(0.0, 2 * np.pi, 8193)
    ct, st = np.cos(t), np.sin(t)
    u = a * np.sign(ct) * np.abs(ct) ** (2.0 / p)
    v = b * np.sign(st) * np.abs(st) ** (2.0 / p)
    X, Z = xc + u * c - v * s, zc + u * s + v * c
    _, _, gz = f_and_grad(X, Z)
    up, lo = gz > 0, gz < 0
    order_up, order_lo = np.argsort(X[up]), np.argsort(X[lo])
    x = np.asarray(x, dtype=float)
    z_up = np.interp(x, X[up][order_up], Z[up][order_up])
    z_lo = np.interp(x, X[lo][order_lo], Z[lo][order_lo])
    inside, outside = 0.5 * (z_up + z_lo), z_up + 0.1 * (a + b)
    for _ in range(80):
        mid = 0.5 * (inside + outside)
        val, _, _ = f_and_grad(x, mid)
        is_out = val > 0
        outside = np.where(is_out, mid, outside)
        inside = np.where(is_out, inside, mid)
    z = 0.5 * (inside + outside)
    _, gx, gz = f_and_grad(x, z)
    norm = np.hypot(gx, gz)
    return z, np.column_stack((gx / norm, gz / norm))


def _x_extent(family, params):
    """Half-open interval of x over which the upper boundary is defined (None = unbounded)."""
    if family == "circle":
        return params["xc"] - params["r"], params["xc"] + params["r"]
    if family in ("ellipse", "superellipse"):
        p = 2.0 if family == "ellipse" else float(params["p"])
        a, b, th = params["a"], params["b"], params["theta"]
        t = np.linspace(0, 2 * np.pi, 8193)
        ct, st = np.cos(t), np.sin(t)
        u = a * np.sign(ct) * np.abs(ct) ** (2.0 / p)
        v = b * np.sign(st) * np.abs(st) ** (2.0 / p)
        X = params["xc"] + u * np.cos(th) - v * np.sin(th)
        return float(X.min()), float(X.max())
    return None


def _family_check(family):
    if family not in FAMILIES:
        raise DataError(None, f"unknown synthetic family {family!r}; known: {', '.join(FAMILIES)}")


def true_z(family, params, x):
    """True boundary height z(x), mm, for the upper (sensor-facing) side.

    Parameters
    ----------
    family : str
    params : dict
        Parameters named as in docs/design.md.
    x : (M,) array_like

    Returns
    -------
    z : (M,) float64
    """
    return _truth(family, params, x)[0]


def true_normal(family, params, x):
    """(M, 2) unit normal of the true boundary at x, pointing toward the sensor (+z side)."""
    return _truth(family, params, x)[1]


def _truth(family, params, x):
    _family_check(family)
    x = np.asarray(x, dtype=float)
    if family == "line":
        phi, rho = params["phi"], params["rho"]
        if np.sin(phi) <= 1e-9:
            raise DataError(None, "synthetic line must not be vertical (sin(phi) > 0)")
        z = (rho - x * np.cos(phi)) / np.sin(phi)
        n = np.broadcast_to([np.cos(phi), np.sin(phi)], (x.size, 2)).copy()
        return z, n
    if family.startswith("poly"):
        coeffs = _poly_coeffs(params)
        u = x - params["x0"]
        z = np.polynomial.polynomial.polyval(u, coeffs)
        dz = np.polynomial.polynomial.polyval(u, np.polynomial.polynomial.polyder(coeffs))
        n = np.column_stack((-dz, np.ones_like(dz)))
        return z, n / np.hypot(n[:, 0], n[:, 1])[:, None]
    if family == "circle":
        xc, zc, r = params["xc"], params["zc"], params["r"]
        dx = x - xc
        if np.any(np.abs(dx) >= r):
            raise DataError(None, "x-range leaves the circle's upper arc")
        dz = np.sqrt(r * r - dx * dx)
        return zc + dz, np.column_stack((dx, dz)) / r
    if family in ("ellipse", "superellipse"):
        lo, hi = _x_extent(family, params)
        if x.size and (x.min() <= lo or x.max() >= hi):
            raise DataError(None, f"x-range leaves the {family}'s upper part [{lo:.3f}, {hi:.3f}]")
        return _implicit_upper(params, x, 2.0 if family == "ellipse" else float(params["p"]))
    # corner: two rays from the vertex (xc, zc), ray 1 to the left (cos(phi1) < 0), ray 2 right
    xc, zc, phi1, phi2 = (params[k] for k in ("xc", "zc", "phi1", "phi2"))
    left_dir, right_dir = (np.cos(phi1), np.sin(phi1)), (np.cos(phi2), np.sin(phi2))
    if not (left_dir[0] < 0 < right_dir[0]):
        raise DataError(None, "synthetic corner needs ray 1 pointing left (cos(phi1) < 0) and "
                              "ray 2 pointing right (cos(phi2) > 0)")
    left = x < xc
    z = np.where(left, zc + (x - xc) * np.tan(phi1), zc + (x - xc) * np.tan(phi2))
    n_left = np.array([-left_dir[1], left_dir[0]])
    n_right = np.array([-right_dir[1], right_dir[0]])
    n_left = n_left if n_left[1] > 0 else -n_left
    n_right = n_right if n_right[1] > 0 else -n_right
    return z, np.where(left[:, None], n_left, n_right)


# --------------------------------------------------------------------------- random truth

def random_params(family, rng=None, x_offset=0.0, z_offset=0.0, width=32.0, coverage=None):
    """Random truth parameters for ``family`` whose upper boundary covers the x-range.

    Parameters
    ----------
    family : str
    rng : {numpy.random.Generator, int}, optional
    x_offset, z_offset : float
        Centre of the x-range and a reference height (line/poly pass through it at x_offset,
        circle/ellipse/superellipse/corner peak near it), mm.
    width : float
        Span of the x-range, mm.
    coverage : float, optional
        circle, ellipse, superellipse only: the fraction (0, 0.9] of the curve's x-extent that
        the x-range spans on its wider side (r or a is set to fit; the other draws are unchanged).
        Near 0.9 the profile reaches down the steep flanks, where a superellipse's rounded
        corners tell it from an ellipse or a polynomial; None keeps the defaults below, whose
        span sees mostly the flatter top.

    Returns
    -------
    params : dict
        Named as in docs/design.md. Ranges: line slope within +/-0.5; polyN the sum of Legendre
        terms ``c_k P_k((x - x0)/(width/2))`` with ``|c_N|`` in [0.3, 0.8] mm (what a degree N-1 fit
        cannot absorb), middle terms within +/-0.5 mm and slope within +/-0.3; circle r in
        [max(8, 1.1 * half span), 40]; (super)ellipse a, b in [10, 30] (a widened to cover the
        span), |theta| < 0.3, p in [3, 6]; corner interior angle 70-110 deg around a downward
        bisector tilted by up to +/-0.25 rad, vertex within the middle half of the span.
    """
    _family_check(family)
    rng = np.random.default_rng(rng)
    half = 0.5 * float(width)
    if width <= 0:
        raise DataError(None, f"width must be positive, got {width}")
    if family == "line":
        slope = rng.uniform(-0.5, 0.5)
        phi = float(np.arctan2(1.0, -slope))
        return {"phi": phi, "rho": float(x_offset * np.cos(phi) + z_offset * np.sin(phi))}
    if family.startswith("poly"):
        order = int(family[4:])
        c = np.zeros(order + 1)
        if order == 1:
            c[1] = rng.choice([-1.0, 1.0]) * rng.uniform(0.05, 0.4) * half
        else:
            c[1] = rng.uniform(-0.3, 0.3) * half
            c[2:order] = rng.uniform(-0.5, 0.5, order - 2)
            c[order] = rng.choice([-1.0, 1.0]) * rng.uniform(0.3, 0.8)
        power_t = np.polynomial.legendre.leg2poly(c)
        a = power_t / half ** np.arange(order + 1)
        a[0] += z_offset
        params = {"x0": float(x_offset)}
        params.update({f"a{k}": float(a[k]) for k in range(order + 1)})
        return params
    shift = rng.uniform(-0.05, 0.05) * width
    need = 1.1 * (half + abs(shift))
    if coverage is not None and not 0 < coverage <= 0.9:
        raise DataError(None, f"coverage must lie in (0, 0.9], got {coverage}")
    if family == "circle":
        r_min = max(8.0, need)
        r = rng.uniform(r_min, max(40.0, 1.5 * r_min))
        if coverage is not None:
            r = (half + abs(shift)) / coverage
        return {"xc": float(x_offset + shift), "zc": float(z_offset - r), "r": float(r)}
    if family in ("ellipse", "superellipse"):
        theta = rng.uniform(-0.3, 0.3)
        # a * cos(theta) bounds the x-extent from below (the superellipse contains the ellipse)
        a_min = max(10.0, need / np.cos(theta))
        a = rng.uniform(a_min, max(30.0, 1.3 * a_min))
        b = rng.uniform(10.0, 30.0)
        params = {"xc": float(x_offset + shift), "zc": float(z_offset - b), "a": float(a),
                  "b": float(b), "theta": float(theta)}
        if family == "superellipse":
            params["p"] = float(rng.uniform(3.0, 6.0))
        if coverage is not None:
            target = (half + abs(shift)) / coverage
            for _ in range(6):  # the x-extent is nearly proportional to a
                lo, hi = _x_extent(family, params)
                params["a"] *= target / (0.5 * (hi - lo))
        return params
    # corner
    interior = np.deg2rad(rng.uniform(70.0, 110.0))
    bisector = -0.5 * np.pi + rng.uniform(-0.25, 0.25)
    return {"xc": float(x_offset + rng.uniform(-0.25, 0.25) * width), "zc": float(z_offset),
            "phi1": float(bisector - 0.5 * interior), "phi2": float(bisector + 0.5 * interior)}


def _params_fit(family, params, x_lo, x_hi):
    """True when the truth's upper boundary is a well-behaved function over [x_lo, x_hi]."""
    try:
        if family == "line":
            return np.sin(params["phi"]) > 0.1
        if family == "circle":
            return params["r"] > 0 and max(abs(x_lo - params["xc"]),
                                           abs(x_hi - params["xc"])) < params["r"] / 1.05
        if family in ("ellipse", "superellipse"):
            if params["a"] <= 0 or params["b"] <= 0 or abs(params["theta"]) > 0.5:
                return False
            if family == "superellipse" and not 1.5 < params["p"] < 10:
                return False
            lo, hi = _x_extent(family, params)
            mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
            return max(abs(x_lo - mid), abs(x_hi - mid)) < half / 1.05
        if family == "corner":
            c1, c2 = np.cos(params["phi1"]), np.cos(params["phi2"])
            inside = x_lo + 1.0 < params["xc"] < x_hi - 1.0
            return bool(c1 < -0.1 and c2 > 0.1 and np.sin(params["phi1"]) < 0
                        and np.sin(params["phi2"]) < 0 and inside)
    except KeyError:
        return False
    return True


# --------------------------------------------------------------------------- planting

def _height_profile(shape, s):
    """Burr height profile over s in [-1, 1] (0 outside), peak 1."""
    a = np.abs(s)
    out = np.zeros_like(s)
    inside = a < 1
    if shape == "triangle":
        out[inside] = 1.0 - a[inside]
    elif shape == "round":
        out[inside] = np.cos(0.5 * np.pi * s[inside])
    elif shape == "flash":
        # thin steep fin: flanks over the outer 15 % of each half-width, flat top between
        out[inside] = np.clip((1.0 - a[inside]) / 0.15, 0.0, 1.0)
    else:
        raise DataError(None, f"unknown burr shape {shape!r}; known: triangle, round, flash")
    return out


def _free_starts(free, length, gap):
    """Start indices s where free[s-gap : s+length+gap] is all True (clipped at the ends)."""
    m = free.size
    if length > m:
        return np.empty(0, dtype=int)
    padded = np.concatenate((np.ones(gap, bool), free, np.ones(gap, bool)))
    csum = np.concatenate(([0], np.cumsum(~padded)))
    window = length + 2 * gap
    starts = np.arange(m - length + 1)
    blocked = csum[starts + window] - csum[starts]
    return starts[blocked == 0]


def _place_runs(free, lengths, rng, gap, what, splittable=False):
    """Place runs of the given lengths on free points; returns a list of index arrays.

    ``splittable`` runs that find no room are split in two (a crowded profile gets shorter
    clutter runs rather than an error).
    """
    runs, queue = [], [int(v) for v in lengths][::-1]
    while queue:
        length = queue.pop()
        starts = _free_starts(free, length, gap)
        if starts.size == 0 and splittable and length > 1:
            queue.extend([length - length // 2, length // 2])
            continue
        if starts.size == 0:
            raise DataError(None, f"no room left to place a run of {length} {what} points; "
                                  f"ask for fewer outliers/dropouts")
        s = int(rng.choice(starts))
        idx = np.arange(s, s + int(length))
        free[max(0, s - gap):s + int(length) + gap] = False
        runs.append(idx)
    return runs


def _clutter_lengths(total, rng):
    lengths, remaining = [], int(total)
    while remaining > 0:
        length = int(rng.integers(20, 201))
        if remaining <= 200:
            length = remaining
        elif remaining - length < 20:
            length = remaining - 20
        lengths.append(length)
        remaining -= length
    return lengths


def _burr_specs(burrs, rng, x_lo, x_hi, burr_height, burr_width, burr_shapes, avoid=None):
    """Normalise ``burrs`` (int or list of dicts) into non-overlapping burr dicts."""
    if isinstance(burrs, (int, np.integer)):
        specs, taken = [], []
        for _ in range(int(burrs)):
            for _attempt in range(1000):
                shape = str(rng.choice(list(burr_shapes)))
                width = rng.uniform(*burr_width)
                if shape == "flash":
                    width *= 0.5
                height = rng.uniform(*burr_height)
                centre = rng.uniform(x_lo + _BURR_MARGIN + 0.5 * width,
                                     x_hi - _BURR_MARGIN - 0.5 * width)
                lo, hi = centre - 0.5 * width, centre + 0.5 * width
                clash = any(lo < t_hi + _BURR_MARGIN and hi > t_lo - _BURR_MARGIN
                            for t_lo, t_hi in taken)
                if avoid is not None and lo - _VERTEX_CLEARANCE < avoid < hi + _VERTEX_CLEARANCE:
                    clash = True
                if not clash:
                    break
            else:
                raise DataError(None, f"cannot fit {burrs} non-overlapping burrs in the x-range")
            taken.append((lo, hi))
            specs.append({"x": float(centre), "height": float(height), "width": float(width),
                          "shape": shape})
        return specs
    specs = []
    for spec in burrs:
        missing = {"x", "height", "width"} - set(spec)
        if missing:
            raise DataError(None, f"burr spec {spec} lacks {sorted(missing)}")
        specs.append({"x": float(spec["x"]), "height": float(spec["height"]),
                      "width": float(spec["width"]), "shape": str(spec.get("shape", "triangle"))})
    spans = sorted((s["x"] - 0.5 * s["width"], s["x"] + 0.5 * s["width"]) for s in specs)
    for lo, hi in spans:
        if lo < x_lo + _BURR_MARGIN or hi > x_hi - _BURR_MARGIN or hi <= lo:
            raise DataError(None, f"burr [{lo:.3f}, {hi:.3f}] must lie {_BURR_MARGIN} mm inside "
                                  f"the x-range [{x_lo:.3f}, {x_hi:.3f}]")
    for (lo1, hi1), (lo2, hi2) in zip(spans, spans[1:]):
        if lo2 < hi1 + _BURR_MARGIN:
            raise DataError(None, f"burrs [{lo1:.3f}, {hi1:.3f}] and [{lo2:.3f}, {hi2:.3f}] "
                                  f"are closer than {_BURR_MARGIN} mm")
    return specs


def _x_grid(family, params, x_offset, width, n_points):
    x_lo, x_hi = x_offset - 0.5 * width, x_offset + 0.5 * width
    extent = _x_extent(family, params)
    if extent is not None:
        # keep clear of the vertical tangents at the ends of the upper part
        mid, half = 0.5 * (extent[0] + extent[1]), 0.5 * (extent[1] - extent[0]) / 1.1
        x_lo, x_hi = max(x_lo, mid - half), min(x_hi, mid + half)
        if x_hi - x_lo <= 0:
            raise DataError(None, f"the {family} with {params} does not cover the x-range")
    return np.linspace(x_lo, x_hi, int(n_points))


def make_profile(family="line", *, n_points=3200, width=32.0, noise=0.005, params=None,
                 x_offset=0.0, z_offset=0.0, burrs=0, burr_height=(0.05, 0.5),
                 burr_width=(0.3, 1.5), burr_shapes=("triangle", "round", "flash"),
                 clutter_fraction=0.0, spikes=0, dropouts=0, outlier_fraction=None, coverage=None,
                 rng=None):
    """One synthetic profile with known truth.

    Parameters
    ----------
    family : str
        One of :data:`FAMILIES`.
    n_points : int
        Points, uniform in x over ``[x_offset - width/2, x_offset + width/2]`` (narrowed for a
        circle/ellipse/superellipse whose upper part is shorter, keeping clear of its vertical
        tangents).
    width, noise : float
        Span and z-noise standard deviation, mm.
    params : dict, optional
        Truth parameters (names of docs/design.md); random (:func:`random_params`) when None.
    x_offset, z_offset : float
        Centre of the x-range and reference height, mm.
    burrs : int or list of dict
        Number of random burrs, or dicts ``{"x", "height", "width", "shape"}`` (mm). Each displaces
        points along the true normal toward the sensor by ``height * profile((x - x_c)/(width/2))``
        with profile triangle, round (half cosine) or flash (steep flanks, flat top; random flash
        burrs are half as wide). Burrs keep 1 mm from each other and from the ends.
    burr_height, burr_width : (2,) float
        Uniform ranges for random burrs, mm.
    burr_shapes : tuple of str
        Shapes random burrs choose from.
    clutter_fraction : float
        Fraction of the points replaced by ghost points 0.5-3 mm below the surface (depth varying
        linearly along each run), in runs of 20-200 points.
    spikes : int
        Isolated runs of 1-3 points displaced in z by +/-(0.2-2) mm.
    dropouts : int
        Gaps of 5-100 points with ``valid = False`` and ``z = NaN`` (at most
        ``n_points // (4 * dropouts)`` long, so short profiles keep most of their points).
    outlier_fraction : float, optional
        In [0, 0.5]: plant burrs, spikes and clutter until exactly this fraction of the valid points
        is outlying (round to the nearest point). The explicitly asked burrs/spikes/clutter count;
        when ``burrs`` and ``spikes`` are 0, random ones cover about 30 % and 5 % of the outliers,
        clutter fills the rest. Raises DataError if the explicit ones already exceed it.
    coverage : float, optional
        Passed to :func:`random_params` when ``params`` is None (circle/ellipse/superellipse).
    rng : {numpy.random.Generator, int}, optional

    Returns
    -------
    SyntheticProfile

    Notes
    -----
    Burr, clutter, spike and dropout points are disjoint; noise is added to every valid point
    (ghost and burr points too). The burr mask marks points with displacement > 0, so it includes
    points near a burr's feet whose displacement is below the noise.
    """
    _family_check(family)
    rng = np.random.default_rng(rng)
    if int(n_points) < 2:
        raise DataError(None, f"n_points must be >= 2, got {n_points}")
    if noise < 0:
        raise DataError(None, f"noise must be >= 0, got {noise}")
    if outlier_fraction is not None and not 0.0 <= outlier_fraction <= 0.5:
        raise DataError(None, f"outlier_fraction must lie in [0, 0.5], got {outlier_fraction}")
    if not 0.0 <= clutter_fraction < 1.0:
        raise DataError(None, f"clutter_fraction must lie in [0, 1), got {clutter_fraction}")
    if params is None:
        params = random_params(family, rng, x_offset=x_offset, z_offset=z_offset, width=width,
                               coverage=coverage)
    params = {k: float(v) for k, v in params.items()}

    x = _x_grid(family, params, x_offset, width, n_points)
    m = x.size
    z_true, normal = _truth(family, params, x)
    x_lo, x_hi = float(x[0]), float(x[-1])

    # gaps of 5-100 points, shorter on short or gap-crowded profiles (at most ~1/4 missing)
    longest = max(5, min(100, m // (4 * max(1, int(dropouts)))))
    dropout_lengths = [int(v) for v in rng.integers(5, longest + 1, int(dropouts))]
    n_valid = m - sum(dropout_lengths)

    # burrs
    random_burrs = isinstance(burrs, (int, np.integer)) and int(burrs) == 0
    n_burrs = burrs
    if outlier_fraction is not None and random_burrs:
        target = round(outlier_fraction * n_valid)
        mean_pts = 0.5 * (burr_width[0] + burr_width[1]) * 0.75 / ((x_hi - x_lo) / (m - 1))
        n_burrs = int(round(0.3 * target / max(mean_pts, 1.0)))
    avoid = params["xc"] if family == "corner" else None
    specs = _burr_specs(n_burrs, rng, x_lo, x_hi, burr_height, burr_width, burr_shapes, avoid)
    if outlier_fraction is not None and random_burrs:
        # random burrs may take at most half of the outlier budget; clutter fills the rest
        budget, kept = 0.5 * round(outlier_fraction * n_valid), []
        for spec in specs:
            s = (x - spec["x"]) / (0.5 * spec["width"])
            pts = int(np.count_nonzero(_height_profile(spec["shape"], s)))
            if pts <= budget:
                kept.append(spec)
                budget -= pts
        specs = kept
    displacement = np.zeros(m)
    segments = []
    for spec in specs:
        s = (x - spec["x"]) / (0.5 * spec["width"])
        d = spec["height"] * _height_profile(spec["shape"], s)
        displacement += d
        inside = d > 0
        segments.append({
            "x_start": spec["x"] - 0.5 * spec["width"], "x_end": spec["x"] + 0.5 * spec["width"],
            "height_mm": float(d.max()) if inside.any() else 0.0,
            "area_mm2": float(np.trapezoid(d, x)),
            "x": spec["x"], "width": spec["width"], "shape": spec["shape"],
            "nominal_height_mm": spec["height"]})
    burr = displacement > 0
    x_meas = x + displacement * normal[:, 0]
    z_meas = z_true + displacement * normal[:, 1]

    free = ~burr
    # spikes: lengths first so clutter can fill the exact outlier budget
    n_spikes = int(spikes)
    if outlier_fraction is not None and int(spikes) == 0:
        n_spikes = int(round(0.05 * round(outlier_fraction * n_valid) / 2.0))
    spike_lengths = [int(v) for v in rng.integers(1, 4, n_spikes)]
    n_clutter = int(round(clutter_fraction * m))
    if outlier_fraction is not None:
        target = int(round(outlier_fraction * n_valid))
        extra = target - int(burr.sum()) - sum(spike_lengths) - n_clutter
        if extra < 0:
            raise DataError(None, f"the requested burrs/spikes/clutter already exceed "
                                  f"outlier_fraction={outlier_fraction}")
        n_clutter += extra

    # dropouts before the other outliers: long gaps need long free stretches
    valid = np.ones(m, bool)
    for idx in _place_runs(free, dropout_lengths, rng, 0, "dropout"):
        valid[idx] = False

    # clutter: ghost points below the surface
    clutter = np.zeros(m, bool)
    for idx in _place_runs(free, _clutter_lengths(n_clutter, rng), rng, _RUN_GAP, "clutter",
                           splittable=True):
        d0, d1 = rng.uniform(0.5, 3.0, 2)
        depth = np.linspace(d0, d1, idx.size)
        z_meas[idx] = z_true[idx] - depth
        clutter[idx] = True

    # noise on every point (applied before spikes so spike sizes are exact offsets)
    z_meas = z_meas + noise * rng.standard_normal(m)

    spike = np.zeros(m, bool)
    for idx in _place_runs(free, spike_lengths, rng, _SPIKE_GAP, "spike"):
        sign = rng.choice([-1.0, 1.0])
        z_meas[idx] += sign * rng.uniform(0.2, 2.0, idx.size)
        spike[idx] = True

    z_meas[~valid] = np.nan

    sensor = np.array([float(x_offset), float(np.nanmax(z_true)) + _SENSOR_STANDOFF])
    return SyntheticProfile(x=x_meas, z=z_meas, valid=valid, family=family, params=params,
                            burr=burr, spike=spike, clutter=clutter,
                            burr_segments=tuple(segments), noise=float(noise), sensor=sensor,
                            displacement=displacement)


# --------------------------------------------------------------------------- sweeps and scans

def _drift_scales(family, params, width):
    """Per-parameter step sizes for drift = 1 (mm for lengths, rad for angles)."""
    if family.startswith("poly"):
        half = 0.5 * width
        scales = {"x0": 0.0}
        scales.update({k: 1.0 / half ** int(k[1:]) for k in params if k.startswith("a")})
        return scales
    angle_names = {"phi", "theta", "phi1", "phi2"}
    return {k: (0.1 if k in angle_names else 0.5 if k == "p" else 1.0) for k in params}


def make_sweep(family, n_profiles, *, drift=0.01, rng=None, params=None, **profile_kw):
    """Consecutive sections of one part: truth parameters random-walk slowly between profiles.

    Parameters
    ----------
    family : str
    n_profiles : int
    drift : float
        Step standard deviation per profile, relative: ``drift`` mm for positions and lengths
        (for polynomials: a change of about ``drift`` mm at the span's ends per coefficient),
        ``0.1 * drift`` rad for angles, ``0.5 * drift`` for the superellipse exponent. A step that
        would leave the family's valid range is reflected (or skipped).
    rng : {numpy.random.Generator, int}, optional
    params : dict, optional
        Truth of the first profile (random when None).
    **profile_kw
        Passed to :func:`make_profile` (``width``, ``x_offset``, ``burrs``, ...).

    Returns
    -------
    list of SyntheticProfile
        ``profiles[i].params`` is the truth of section i.
    """
    _family_check(family)
    rng = np.random.default_rng(rng)
    width = float(profile_kw.get("width", 32.0))
    x_offset = float(profile_kw.get("x_offset", 0.0))
    if params is None:
        params = random_params(family, rng, x_offset=x_offset,
                               z_offset=float(profile_kw.get("z_offset", 0.0)), width=width,
                               coverage=profile_kw.pop("coverage", None))
    params = {k: float(v) for k, v in params.items()}
    scales = _drift_scales(family, params, width)
    x_lo, x_hi = x_offset - 0.5 * width, x_offset + 0.5 * width
    profiles = []
    for i in range(int(n_profiles)):
        if i:
            step = {k: drift * scales[k] * rng.standard_normal() for k in params}
            for sign in (1.0, -1.0):
                trial = {k: v + sign * step[k] for k, v in params.items()}
                if _params_fit(family, trial, x_lo, x_hi):
                    params = trial
                    break
        seed = int(rng.integers(2**63 - 1))
        profiles.append(make_profile(family, params=params, rng=seed, **profile_kw))
    return profiles


def to_scan(profiles, y=None):
    """Stack profiles into a :class:`deburr_lab.io.Scan` (padded with invalid NaN rows).

    Parameters
    ----------
    profiles : sequence of SyntheticProfile (or anything with ``x``, ``z``, ``valid``)
    y : (N,) array_like, optional
        Position of each profile along the scan, mm; default ``0, 1, 2, ...`` (1 mm pitch).

    Returns
    -------
    deburr_lab.io.Scan
        ``meta["reader"] == "synthetic"``; ``meta["families"]`` lists each profile's family.
    """

    profiles = list(profiles)
    return Scan.from_profiles(profiles, y=y, meta={
        "reader": "synthetic", "families": [getattr(p, "family", None) for p in profiles]})
