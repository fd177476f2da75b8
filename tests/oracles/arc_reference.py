"""``ClosedCurve.evaluate(x_range, n)`` as it was before the coarse search: every one of the 16 n
grid angles evaluated (the test oracle of the faster form in ``deburr_lab.models.conic``)."""
import math

import numpy as np


def evaluate_upper_arc(model, x_range, n):
    lo, hi = float(min(x_range)), float(max(x_range))
    t = np.linspace(0.0, 2 * math.pi, 16 * n, endpoint=False)
    pts = model._param_points(t)
    inside = (pts[:, 0] >= lo) & (pts[:, 0] <= hi)
    if not inside.any():
        return np.empty((0, 2))
    if inside.all():
        return model._param_points(np.linspace(0.0, 2 * math.pi, n))
    start = int(np.argmin(inside))
    roll = np.roll(inside, -start)
    idx = np.roll(np.arange(t.size), -start)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], roll.astype(int), [0]])))
    runs = [(edges[i], edges[i + 1]) for i in range(0, edges.size, 2)]
    best = max(runs, key=lambda r: pts[idx[r[0]:r[1]], 1].mean())
    ta, tb = t[idx[best[0]]], t[idx[best[1] - 1]]
    if tb < ta:
        tb += 2 * math.pi
    return model._param_points(np.linspace(ta, tb, n))
