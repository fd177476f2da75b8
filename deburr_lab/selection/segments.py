"""Splitting a section into segments at kinks, gaps and model changes (paper Sec. 2.1 step 2)."""
from __future__ import annotations

import math

import numpy as np

from deburr_lab import models as _models
from deburr_lab.errors import DataError
from deburr_lab.selection.noise import estimate_noise, robust_scale
from deburr_lab.selection.residuals import positions_of, residual_tests
from deburr_lab.selection.select import NOISE_FACTOR

__all__ = ['split_segments']


# --- Segments ----------------------------------------------------------------------------------
def _window_axes(pts, w):
    """Total-least-squares direction (radians, modulo pi) of every window ``[k, k + w)``."""
    q = pts - pts.mean(axis=0)
    x, z = q[:, 0], q[:, 1]
    c = np.vstack([np.zeros(5), np.cumsum(np.column_stack([x, z, x * x, z * z, x * z]), axis=0)])
    m = (c[w:] - c[:-w]) / w
    cxx, czz, cxz = m[:, 2] - m[:, 0] ** 2, m[:, 3] - m[:, 1] ** 2, m[:, 4] - m[:, 0] * m[:, 1]
    return 0.5 * np.arctan2(2.0 * cxz, cxx - czz)

def split_segments(points, method="curvature", *, window=None, angle=math.radians(15.0),
                   min_points=20, max_gap=8.0, noise=None, candidates=("line", "circle"),
                   noise_factor=NOISE_FACTOR):
    """Split an ordered profile into segments that each get their own model.

    Parameters
    ----------
    points : (N, 2) array
        Profile points in scan order.
    method : {"curvature", "sequential"}
        "curvature": breakpoints at peaks of the turning angle between the total-least-squares
        directions of the ``w`` points before and after each point, above ``angle`` (corners,
        edges, kinks; a line fit per window shrugs off single outliers), and at gaps (a step
        between neighbours over ``max_gap`` times the median step: shadows, dropouts).
        "sequential": grow each segment from its start as far as one of ``candidates`` fits it
        (robust residual scale <= ``noise_factor`` noise and :func:`residual_tests` pass),
        found by doubling then bisection of the end; catches tangent joins too (line into arc).
    window : int, optional
        Window in points for "curvature" (default ``max(8, N // 64)``).
    angle : float
        Turning angle threshold, radians.
    min_points : int
        Shortest segment between turning-angle breaks (gap breaks may leave shorter ones).
    max_gap : float or None
        Gap factor for "curvature"; None or 0 disables gap breaks.
    noise : float, optional
        Noise sigma for "sequential" (default :func:`estimate_noise`).

    Returns
    -------
    list of (int, int)
        ``(start, stop)`` index ranges (stop exclusive) covering ``0..N`` in order.
    """
    pts = _models.as_points(points, min_rows=3)
    n = pts.shape[0]
    min_points = max(int(min_points), 2)
    if n < 2 * min_points:
        return [(0, n)]
    if method == "curvature":
        w = max(8, n // 64) if window is None else int(window)
        if w < 2 or 2 * w >= n:
            raise DataError(None, f"split_segments: window {w} does not fit {n} points")
        axis = _window_axes(pts, w)                  # axis[k]: TLS direction of [k, k + w)
        i = np.arange(w, n - w + 1)                  # a break before point i
        turn = np.abs((axis[i] - axis[i - w] + math.pi / 2) % math.pi - math.pi / 2)
        step = np.hypot(*np.diff(pts, axis=0).T)
        gap_limit = max_gap * float(np.median(step)) if max_gap else np.inf
        breaks = [int(k) + 1 for k in np.flatnonzero(step > gap_limit)]
        sep = max(min_points, w)
        for k in np.argsort(-turn, kind="stable"):
            if turn[k] <= angle:
                break
            b = int(i[k])
            if b < min_points or n - b < min_points:
                continue
            if all(abs(b - o) >= sep for o in breaks):
                breaks.append(b)
        edges = [0, *sorted(set(breaks)), n]
        return [(edges[j], edges[j + 1]) for j in range(len(edges) - 1)]
    if method == "sequential":
        sigma = estimate_noise(pts) if noise is None else float(noise)
        sigma = sigma if sigma > 0 else 1e-12
        classes = [_models.get_model(c) for c in candidates]

        def fits(a, b):
            seg = pts[a:b]
            for cls in classes:
                if seg.shape[0] < max(cls.min_samples + 2, 12):
                    continue
                m = cls.from_estimate(seg)
                if not m:
                    continue
                r = m.residuals(seg)
                if robust_scale(r) > noise_factor * sigma:
                    continue
                if residual_tests(r, positions=positions_of(seg), noise=sigma).passed:
                    return True
            return False

        out, start = [], 0
        while start < n:
            if n - start < 2 * min_points:
                out.append((start, n))
                break
            good, step, bad = start + min_points, min_points, None
            while good < n:
                trial = min(n, start + 2 * step)
                if not fits(start, trial):
                    bad = trial
                    break
                good, step = trial, 2 * step
            if bad is not None:
                while bad - good > 1:
                    mid = (good + bad) // 2
                    if fits(start, mid):
                        good = mid
                    else:
                        bad = mid
            stop = good if n - good >= min_points else n
            out.append((start, stop))
            start = stop
        return out
    raise DataError(None, "split_segments: method must be 'curvature' or 'sequential', "
                          f"got {method!r}")
