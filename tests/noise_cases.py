"""Varied-noise scans (issue 13 req. 1), a generator of its own (not ``deburr_lab.sim``): each
profile of a 50-profile scan has its own z-noise (2-10 um, Gaussian), optionally a shiny band of
3-5x that noise over 3-8 mm on half the profiles, 5 % multipath clutter 0.5-3 mm below, six
spikes and dropout gaps; burr scans add 1-3 cos**2 bumps of 6-20 local sigmas. ``evaluate`` runs
the engine (``process_scan``, automatic epsilon) and counts clean profiles with a false burr
segment (> 0.05 mm) and planted burrs found - or, with ``local``, applies 3 x
``fit.threshold.local_noise_scale`` as epsilon to the engine's oriented distances (what the
burr stage can use)."""
import numpy as np

from deburr_lab import burrs as B
from deburr_lab.engine import process_scan
from deburr_lab.fit.threshold import local_noise_scale
from deburr_lab.io.scan import Scan

__all__ = ["make_scan", "evaluate"]

def true_z(family, x, gen):
    """A random line, quartic or circular arc over ``x``."""
    if family == "line":
        return gen.uniform(-0.05, 0.05) * x + gen.uniform(-1, 1)
    if family == "poly4":
        c = gen.uniform(-1, 1, 5) * np.array([1, 0.05, 0.01, 0.0005, 0.00003])
        return np.polyval(c[::-1], x)
    r = gen.uniform(25, 60)
    return np.sqrt(r * r - x * x) - r

def make_scan(family, n_prof, seed, burrs, bands):
    """``(Scan, truth)``: ``n_prof`` profiles of 3,200 points; truth per profile is a list of
    planted burrs ``(x_start, x_end, height)``."""
    gen = np.random.default_rng(seed)
    M = 3200
    X = np.zeros((n_prof, M)); Z = np.zeros((n_prof, M)); V = np.ones((n_prof, M), bool)
    truth = []
    for i in range(n_prof):
        x = np.linspace(-16, 16, M) + gen.uniform(-0.2, 0.2)
        z0 = true_z(family, x - x.mean(), gen)
        sigma = gen.uniform(0.002, 0.010)
        s = np.full(M, sigma)
        if bands and gen.random() < 0.5:
            c = gen.uniform(-10, 10); w = gen.uniform(3, 8)
            s[np.abs(x - c) < w / 2] *= gen.uniform(3, 5)
        z = z0 + gen.normal(0, 1, M) * s
        # clutter below, spikes, dropouts
        k = gen.choice(M, int(0.05 * M), replace=False); z[k] -= gen.uniform(0.5, 3, k.size)
        k = gen.choice(M, 6, replace=False); z[k] += gen.choice([-1, 1], 6) * gen.uniform(0.3, 2, 6)
        segs = []
        if burrs:
            for _ in range(int(gen.integers(1, 4))):
                c = gen.uniform(-13, 13); w = gen.uniform(0.4, 2.0)
                h = gen.uniform(6, 20) * s[np.argmin(np.abs(x - c))]
                m = np.abs(x - c) < w / 2
                z[m] += h * np.cos(np.pi * (x[m] - c) / w) ** 2
                segs.append((c - w / 2, c + w / 2, h))
        for _ in range(int(gen.integers(0, 3))):
            c = gen.uniform(-15, 15); V[i, np.abs(x - c) < gen.uniform(0.1, 0.5)] = False
        z[~V[i]] = np.nan
        X[i], Z[i] = x, z
        truth.append(segs)
    scan = Scan(x=X, z=Z, valid=V, y=np.arange(n_prof, dtype=float), ids=np.arange(n_prof),
                counts=np.full(n_prof, M), source=None, meta={})
    return scan, truth

def chains(mask, min_points=4, max_gap=2):
    """(first, last) index of the runs of ``mask`` (gaps of up to ``max_gap`` merged) with at
    least ``min_points`` True entries (the burr stage's chaining)."""
    idx = np.flatnonzero(mask)
    out = []
    if idx.size == 0: return out
    start = prev = idx[0]
    for j in idx[1:]:
        if j - prev > max_gap + 1:
            out.append((start, prev)); start = j
        prev = j
    out.append((start, prev))
    return [(a, b) for a, b in out if np.count_nonzero(mask[a:b + 1]) >= min_points]

def evaluate(family, scan, truth, local=False):
    """``(clean profiles with a false burr, planted burrs found, planted burrs)``."""
    false_profiles, found, total = 0, 0, 0
    for i, res in enumerate(process_scan(scan, model=family, rng=1)):
        if not hasattr(res, "burrs"):
            continue
        p = scan.profile(i)
        xs = p.x[p.valid]
        if local:
            pts = p.points
            d = B.oriented_distance(res.model, pts, res.sensor)
            sig = local_noise_scale(pts)
            glob = B.robust_scale(d[res.inlier[p.valid]]) if res.inlier.any() else np.median(sig)
            eps = 3.0 * np.maximum(sig, max(0.5 * glob, B.SENSOR_PRECISION))
            segs = [(xs[a], xs[b]) for a, b in chains(d > eps)]
        else:
            segs = [(s.x_start, s.x_end) for s in res.burrs.segments]
        segs = [s for s in segs if s[1] - s[0] > 0.05]
        planted = truth[i]
        if not planted:
            false_profiles += bool(segs)
        else:
            for (a, b, h) in planted:
                total += 1
                found += any(sa <= b and sb >= a for sa, sb in segs)
    return false_profiles, found, total
