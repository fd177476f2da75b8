"""An independent generator of two-face edge profiles (not ``deburr_lab.sim.synthetic``): the
corner cases of issue 13 req. 2, for the corner tests and ``benchmarks/bench_ransac.py``.

What differs from the package's generator, on purpose: points are spaced evenly along the
contour (a sensor looking along the edge's bisector), not in x; the noise is along z with
Student-t tails and a short correlation (AR(1)); bends run from 10 to 170 degrees in any tilt
where both faces stay visible from above, ridges and grooves; a face may be as short as 15 % of
the profile; burrs are half-sine bumps, rectangular fins and saw teeth pushed up along z (not
along the normal), also ON the vertex (a bead on a ridge, flash filling a groove); sub-surface
clutter comes in clusters and as a ghost line under a face; the points around the vertex can
drop out. The truth is the vertex and the two ray directions.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["CornerCase", "corner_case", "corner_set", "shallow_set"]


@dataclass(frozen=True)
class CornerCase:
    """One generated edge profile and its truth.

    Attributes
    ----------
    points : (N, 2) float
        Profile points (x, z), mm, in contour order.
    vertex : (2,) float
        True vertex, mm.
    phi1, phi2 : float
        True ray directions from the vertex (left face, right face), radians.
    noise : float
        z-noise scale (the Student-t's standard deviation), mm.
    bend_deg : float
        Change of direction between the faces (180 - interior angle), degrees.
    ridge : bool
        Convex edge (material below the vertex) or groove.
    outlier : (N,) bool
        Points that are not on a face (burrs, clutter, spikes).
    outlier_fraction : float
    face_fraction : float
        Contour length of the shorter face / the whole contour.
    vertex_burr, vertex_dropout : bool
    """

    points: np.ndarray
    vertex: np.ndarray
    phi1: float
    phi2: float
    noise: float
    bend_deg: float
    ridge: bool
    outlier: np.ndarray
    outlier_fraction: float
    face_fraction: float
    vertex_burr: bool
    vertex_dropout: bool


def _dir(a):
    return np.array([math.cos(a), math.sin(a)])


def _ar1_t(gen, n, sigma, rho=0.25, df=5):
    """AR(1) noise with Student-t innovations, unit-variance scaled to ``sigma``."""
    e = gen.standard_t(df, n) * math.sqrt((df - 2) / df)
    out = np.empty(n)
    acc = 0.0
    k = math.sqrt(1.0 - rho * rho)
    for i in range(n):
        acc = rho * acc + k * e[i]
        out[i] = acc
    return sigma * out


def corner_case(rng=None, *, bend_deg=None, outlier_fraction=None, face_fraction=None,
                n_points=None, noise=None, vertex_burr=None, vertex_dropout=None, ridge=None):
    """One seeded edge profile (see the module docstring); every unset parameter is drawn.

    Parameters
    ----------
    rng : numpy.random.Generator or int, optional
    bend_deg : float, optional
        10-170 degrees.
    outlier_fraction : float, optional
        Share of the points that are burrs, clutter or spikes (0-0.5).
    face_fraction : float, optional
        Share of the contour on the shorter face (0.15-0.5).
    n_points : int, optional
        Points before dropouts (800-3200).
    noise : float, optional
        z-noise, mm (0.002-0.010).
    vertex_burr, vertex_dropout, ridge : bool, optional

    Returns
    -------
    CornerCase
    """
    gen = np.random.default_rng(rng)
    bend = float(gen.uniform(10, 170) if bend_deg is None else bend_deg)
    frac_out = float(gen.uniform(0.0, 0.5) if outlier_fraction is None else outlier_fraction)
    ff = float(gen.uniform(0.15, 0.5) if face_fraction is None else face_fraction)
    n = int(gen.integers(800, 3201) if n_points is None else n_points)
    sigma = float(gen.uniform(0.002, 0.010) if noise is None else noise)
    vb = bool(gen.random() < 0.4) if vertex_burr is None else bool(vertex_burr)
    vd = bool(gen.random() < 0.4) if vertex_dropout is None else bool(vertex_dropout)
    is_ridge = bool(gen.random() < 0.5) if ridge is None else bool(ridge)
    length = float(gen.uniform(20.0, 40.0))
    # Geometry: half the interior angle h; both rays within 75 deg of the horizontal (visible
    # from above, at most a 75 deg slope) after a random tilt.
    h = math.radians(180.0 - bend) / 2.0
    base = -math.pi / 2 if is_ridge else math.pi / 2
    lim = math.radians(75.0)
    # right ray angle: base + s*h + tilt, left ray: base - s*h + tilt (s = +1 ridge, -1 groove)
    s = 1.0 if is_ridge else -1.0
    # slope angles (from the horizontal, going away from the vertex) before the tilt; a tilt t
    # adds t to the right ray's and subtracts it from the left ray's
    sr = base + s * h
    sl = math.pi - (base - s * h)
    sr = math.atan2(math.sin(sr), math.cos(sr))
    sl = math.atan2(math.sin(sl), math.cos(sl))
    lo = max(-lim - sr, sl - lim)
    hi = min(lim - sr, sl + lim)
    tilt = float(gen.uniform(lo, hi)) if hi > lo else 0.0
    a_right = base + s * h + tilt
    a_left = base - s * h + tilt
    d1, d2 = _dir(a_left), _dir(a_right)
    vertex = np.array([gen.uniform(-5.0, 5.0), gen.uniform(-2.0, 2.0)])
    left_len = length * (ff if gen.random() < 0.5 else 1.0 - ff)
    right_len = length - left_len
    # Even spacing along the contour, jittered.
    t = np.sort(gen.uniform(-left_len, right_len, n))
    pts = np.where(t[:, None] < 0, vertex + np.outer(-t, d1), vertex + np.outer(t, d2))
    on_face = np.ones(n, bool)
    disp = np.zeros(n)
    n_out = int(round(frac_out * n))
    kinds = gen.permutation(["bump", "fin", "saw", "cluster", "ghost", "spike"])
    budget = n_out
    outlier = np.zeros(n, bool)

    def take(mask, cap=None):
        """Mark up to ``min(cap, budget)`` new points of ``mask`` as outliers; return them."""
        nonlocal budget
        new = mask & ~outlier
        k = min(int(new.sum()), budget, budget if cap is None else int(cap))
        idx = np.flatnonzero(new)[:k]
        new = np.zeros(n, bool)
        new[idx] = True
        outlier[new] = True
        budget -= k
        return new

    if vb and budget > 0:
        # A bead on a ridge's apex / flash rising out of a groove: 0.3-1.5 mm wide, 0.05-0.6 mm.
        w = gen.uniform(0.3, 1.5)
        hgt = gen.uniform(0.05, 0.6)
        m = take(np.abs(t) < w / 2)
        disp[m] = hgt * np.cos(np.pi * t[m] / w) ** 2 + (0.0 if is_ridge else 0.5 * hgt)
    for kind in kinds:
        if budget <= 0:
            break
        share = budget if kind == kinds[-1] else int(budget * gen.uniform(0.2, 0.6))
        if share <= 0:
            continue
        if kind in ("bump", "fin", "saw"):
            # burrs along the faces, away from the vertex by at least 0.5 mm
            tries = 0
            while share > 0 and tries < 40:
                tries += 1
                w = gen.uniform(0.3, 2.5)
                c = gen.uniform(-left_len + w, right_len - w)
                if abs(c) < 0.5 + w / 2:
                    c = math.copysign(0.5 + w / 2 + gen.uniform(0, 2), c if c else 1.0)
                m = np.abs(t - c) < w / 2
                m = take(m, share)
                if not m.any():
                    continue
                share -= int(m.sum())
                hgt = gen.uniform(0.04, 0.5)
                u = (t[m] - (c - w / 2)) / w
                if kind == "bump":
                    disp[m] = hgt * np.sin(np.pi * u)
                elif kind == "fin":
                    disp[m] = hgt
                else:
                    disp[m] = hgt * ((4 * u) % 1.0)
        elif kind == "spike":
            idx = gen.choice(np.flatnonzero(~outlier), min(share, int((~outlier).sum())),
                             replace=False)
            m = np.zeros(n, bool)
            m[idx] = True
            m = take(m, share)
            disp[m] = gen.choice([-1.0, 1.0], int(m.sum())) * gen.uniform(0.3, 5.0, int(m.sum()))
        else:
            # sub-surface clutter: clusters (multipath) or a ghost line under one face
            if kind == "cluster":
                tries = 0
                while share > 0 and tries < 40:
                    tries += 1
                    c = gen.uniform(-left_len, right_len)
                    w = gen.uniform(0.5, 4.0)
                    m = take((np.abs(t - c) < w / 2) & (gen.random(n) < 0.7), share)
                    k = int(m.sum())
                    share -= k
                    disp[m] = -gen.uniform(0.2, 3.0, k)
            else:
                face = gen.random() < 0.5
                sel = (t < 0) if face else (t > 0)
                # (a ghost takes at most 60 % of its face: the real surface keeps the rest)
                m = take(sel & (gen.random(n) < min(0.6, 2 * share / max(int(sel.sum()), 1))),
                         share)
                k = int(m.sum())
                off = gen.uniform(0.4, 2.0)
                slope = gen.uniform(-0.1, 0.1)
                disp[m] = -(off + slope * np.abs(t[m]))
    on_face &= ~outlier
    z = pts[:, 1] + disp + _ar1_t(gen, n, sigma)
    x = pts[:, 0]
    keep = np.ones(n, bool)
    if vd:
        gap = gen.uniform(0.2, 2.0)
        keep &= ~((t > -gap * gen.uniform(0.2, 0.8)) & (t < gap))
    for _ in range(int(gen.integers(0, 3))):
        c = gen.uniform(-left_len, right_len)
        keep &= ~(np.abs(t - c) < gen.uniform(0.1, 1.0))
    points = np.column_stack([x, z])[keep]
    out = outlier[keep]
    # the shorter face's share of the contour
    return CornerCase(points=points, vertex=vertex, phi1=math.atan2(d1[1], d1[0]),
                      phi2=math.atan2(d2[1], d2[0]), noise=sigma, bend_deg=bend,
                      ridge=is_ridge, outlier=out, outlier_fraction=float(out.mean()),
                      face_fraction=min(left_len, right_len) / length, vertex_burr=vb,
                      vertex_dropout=vd)


def corner_set(n=120, seed=13):
    """``n`` seeded cases over the whole range: bends 10-170 deg, faces down to 15 %, 0-50 %
    outliers, burrs and dropouts at the vertex (each in ~40 % of the cases)."""
    return [corner_case([seed, i]) for i in range(n)]


def shallow_set(n=40, seed=17):
    """The issue's shallow corners: 20-45 deg bends, 30-45 % outliers (burrs on the faces and at
    the vertex, sub-surface clutter) and dropouts."""
    out = []
    for i in range(n):
        g = np.random.default_rng([seed, i])
        out.append(corner_case(g, bend_deg=float(g.uniform(20, 45)),
                               outlier_fraction=float(g.uniform(0.30, 0.45))))
    return out
