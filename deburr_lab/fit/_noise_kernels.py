"""Compiled step of :func:`deburr_lab.fit.threshold.local_noise_scale` (numba, cached on disk);
imported by ``fit/threshold.py`` only. Its numpy form is ``tests/oracles/noise_reference.py``.

The engine reads the local noise of every fitted profile for its automatic epsilon; in numpy
the profile's dozen array passes and a median per block cost ~0.4 ms of CPU per 3,200 points,
as much as a compiled line fit.
"""
import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def _chord_distances(x, z, slope_half, out):
    """Per interior point: its vertical distance from the chord of its two neighbours, scaled
    to unit variance for independent z-noise, times ``cos`` of the slope of a wider chord (an
    orthogonal distance); NaN at the two ends and where undefined."""
    n = x.shape[0]
    h = min(slope_half, (n - 1) // 2)
    out[0] = np.nan
    out[n - 1] = np.nan
    for i in range(1, n - 1):
        dx = x[i + 1] - x[i - 1]
        w2 = (x[i] - x[i - 1]) / dx
        w1 = 1.0 - w2
        v = (z[i] - (w1 * z[i - 1] + w2 * z[i + 1])) / math.sqrt(1.0 + w1 * w1 + w2 * w2)
        lo = max(i - h, 0)
        hi = min(i + h, n - 1)
        cx = x[hi] - x[lo]
        cz = z[hi] - z[lo]
        cos = abs(cx) / math.sqrt(cx * cx + cz * cz)
        d = abs(v) * cos
        out[i] = d if math.isfinite(d) else np.nan


@njit(**_JIT)
def local_scale(x, z, block, slope_half, q50, floor, out):
    """The noise sigma along one profile into ``out`` (N,): per block of ``block`` points the
    median of the chord distances / ``q50``, each block raised to the largest of itself and its
    two neighbours, interpolated linearly between the block centres, at least ``floor``
    (``local_noise_scale``'s rule; the blocks' edges are ``numpy.linspace(0, N, nb + 1)``'s)."""
    n = x.shape[0]
    d = np.empty(n)
    _chord_distances(x, z, slope_half, d)
    nb = max(1, n // block)
    step = n / nb
    edges = np.empty(nb + 1, np.int64)
    for k in range(nb):
        edges[k] = int(k * step)
    edges[nb] = n
    sig = np.empty(nb)
    vals = np.empty(n)
    n_ok = 0
    for k in range(nb):
        m = 0
        for j in range(edges[k], edges[k + 1]):
            if math.isfinite(d[j]):
                vals[m] = d[j]
                m += 1
        if m:
            sig[k] = np.median(vals[:m]) / q50
            n_ok += 1
        else:
            sig[k] = np.nan
    if n_ok == 0:
        out[:] = max(floor, 0.0)
        return
    if n_ok < nb:
        fill = np.nanmedian(sig)
        for k in range(nb):
            if math.isnan(sig[k]):
                sig[k] = fill
    if nb >= 3:
        raised = np.empty(nb)
        for k in range(nb):
            a = sig[max(k - 1, 0)]
            c = sig[min(k + 1, nb - 1)]
            raised[k] = max(a, sig[k], c)
        sig = raised
    # np.interp at the points 0..N-1 over the block centres
    j = 0
    for i in range(n):
        c0 = 0.5 * (edges[0] + edges[1]) - 0.5
        cl = 0.5 * (edges[nb - 1] + edges[nb]) - 0.5
        if i <= c0:
            v = sig[0]
        elif i >= cl:
            v = sig[nb - 1]
        else:
            while 0.5 * (edges[j + 1] + edges[j + 2]) - 0.5 <= i:
                j += 1
            xa = 0.5 * (edges[j] + edges[j + 1]) - 0.5
            xb = 0.5 * (edges[j + 1] + edges[j + 2]) - 0.5
            slope = (sig[j + 1] - sig[j]) / (xb - xa)
            v = slope * (i - xa) + sig[j]
        out[i] = max(v, floor)


@njit(**_JIT)
def local_scales(x, z, nv, block, slope_half, q50, floor, relative, out):
    """:func:`local_scale` of each profile ``i`` of a packed batch (its ``nv[i]`` points in
    ``x[i], z[i]``) into ``out[i]``; with ``relative`` divided by the profile's median scale
    (its typical level: 1 there); NaN past ``nv[i]`` and for profiles of fewer than 3 points
    (or a median scale that is not > 0)."""
    for i in range(x.shape[0]):
        k = nv[i]
        out[i, max(k, 0):] = np.nan
        if k < 3:
            out[i, :max(k, 0)] = np.nan
            continue
        row = out[i, :k]
        local_scale(x[i, :k], z[i, :k], block, slope_half, q50, floor, row)
        if relative:
            m = np.median(row)
            if m > 0.0 and math.isfinite(m):
                for j in range(k):
                    row[j] = row[j] / m
            else:
                row[:] = np.nan
