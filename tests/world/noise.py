"""This world's measurement errors: slope- and reflectance-dependent, correlated range noise,
z quantisation, speckle, spikes above and multipath ghosts below the surface, dropout runs.

The noise acts along the laser ray (a triangulation sensor measures range). Its range size is
``sigma_r = sigma0 * reflectance(x) * (1 + SLOPE_GAIN * sin(incidence)**2)`` and its component
along the surface normal - what a fitted boundary sees, the truth's per-point ``sigma`` - is
``sigma_r * cos(incidence)``. Why these forms (not those of deburr_lab.sim.synthetic, which adds
white Gaussian z noise of one sigma per profile):

- the range uncertainty of laser triangulation grows as the spot stretches on an inclined face
  (speckle: Dorsch, Hausler & Herrmann, Appl. Opt. 33(7), 1994); the gain 1.5 is chosen, not
  measured;
- shiny bands (polished or wet areas of a casting) with 3-5x the noise (issue 13's spread of
  2-10 um between matte and shiny areas), smooth edges over ~0.3 mm;
- AR(1) correlation between neighbouring points: the laser spot (~30-50 um) is wider than the
  point pitch (~10 um), so neighbours share speckle grains; phi in [0.2, 0.6].
"""
import numpy as np
from scipy.signal import lfilter

__all__ = ["SLOPE_GAIN", "shiny_factor", "draw_bands", "range_sigma", "ar1", "runs", "isolated"]

SLOPE_GAIN = 1.5
SHINY_GAIN = (3.0, 5.0)
SHINY_WIDTH = (1.0, 6.0)     # mm
SHINY_EDGE = 0.3             # mm, tanh edge length of a band


def shiny_factor(x, bands):
    """(M,) noise multiplier at x for bands ``[(centre, width, gain), ...]`` (1 off the bands)."""
    f = np.ones_like(x, dtype=float)
    for c, w, g in bands:
        inside = 0.5 * (np.tanh((x - (c - 0.5 * w)) / SHINY_EDGE)
                        - np.tanh((x - (c + 0.5 * w)) / SHINY_EDGE))
        f += (g - 1.0) * inside
    return f


def draw_bands(rng, n, x_lo, x_hi):
    """``n`` shiny bands inside [x_lo, x_hi]: ``[(centre, width, gain), ...]``."""
    return [(float(rng.uniform(x_lo + 2, x_hi - 2)), float(rng.uniform(*SHINY_WIDTH)),
             float(rng.uniform(*SHINY_GAIN))) for _ in range(int(n))]


def range_sigma(sigma0, x, incidence, bands, ramp=0.0):
    """(M,) standard deviation of the range noise (along the ray), mm.

    ``ramp`` is a slow reflectance trend along the profile (relative change end to end).
    """
    span = max(float(np.nanmax(x) - np.nanmin(x)), 1e-9) if x.size else 1.0
    trend = 1.0 + ramp * (x - np.nanmean(x)) / span
    return sigma0 * trend * shiny_factor(x, bands) * (1.0 + SLOPE_GAIN * np.sin(incidence) ** 2)


def ar1(n, phi, rng):
    """(n,) unit-variance AR(1) series ``e_i = phi e_{i-1} + sqrt(1 - phi^2) w_i``, stationary
    from its first point."""
    w = rng.standard_normal(int(n))
    scale = np.sqrt(1.0 - phi * phi)
    if w.size:
        w[0] /= scale
    return lfilter([scale], [1.0, -phi], w)


def runs(free, lengths, rng, gap=0):
    """Place runs of the given lengths on ``free`` points (in place: taken points become False).

    Returns a list of index arrays; a run that finds no room is dropped (a crowded profile gets
    fewer artefacts, not an error).
    """
    out = []
    m = free.size
    for length in lengths:
        length = int(length)
        if length <= 0 or length > m:
            continue
        padded = np.concatenate((np.zeros(gap, bool), free, np.zeros(gap, bool)))
        blocked = np.concatenate(([0], np.cumsum(~padded)))
        window = length + 2 * gap
        starts = np.arange(m - length + 1)
        ok = blocked[starts + window] - blocked[starts] == 0
        if not ok.any():
            continue
        s = int(rng.choice(starts[ok]))
        free[max(0, s - gap):s + length + gap] = False
        out.append(np.arange(s, s + length))
    return out


def isolated(free, count, rng, gap):
    """``count`` single points on ``free`` rows, each ``gap`` rows clear of the others."""
    return runs(free, [1] * int(count), rng, gap=gap)
