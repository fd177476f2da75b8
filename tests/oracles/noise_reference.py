"""The numpy form of :func:`deburr_lab.fit.threshold.local_noise_scale` (its compiled step is
``deburr_lab/fit/_noise_kernels.py``): the test oracle, the same rule line by line."""
import numpy as np

from deburr_lab.fit.threshold import ABS_NORMAL_Q50, LOCAL_BLOCK, LOCAL_SLOPE_HALF


def local_noise_scale_reference(points, block=LOCAL_BLOCK, floor=0.0):
    """(N,) noise sigma along one profile (see ``local_noise_scale``)."""
    pts = np.asarray(points, dtype=float)
    n = pts.shape[0]
    if n < 3:
        return np.full(n, max(floor, 0.0))
    block = max(8, int(block))
    x, z = pts[:, 0], pts[:, 1]
    dx = x[2:] - x[:-2]
    with np.errstate(invalid="ignore", divide="ignore"):
        w2 = (x[1:-1] - x[:-2]) / dx
        w1 = 1.0 - w2
        v = (z[1:-1] - (w1 * z[:-2] + w2 * z[2:])) / np.sqrt(1.0 + w1 * w1 + w2 * w2)
        h = min(LOCAL_SLOPE_HALF, (n - 1) // 2)
        i = np.arange(1, n - 1)
        lo = np.clip(i - h, 0, n - 1)
        hi = np.clip(i + h, 0, n - 1)
        cos = np.abs(x[hi] - x[lo]) / np.hypot(x[hi] - x[lo], z[hi] - z[lo])
        d = np.abs(v) * cos
    d = np.concatenate([[np.nan], d, [np.nan]])        # (one per point; the ends have none)
    d[~np.isfinite(d)] = np.nan
    nb = max(1, n // block)
    edges = np.linspace(0, n, nb + 1).astype(int)
    sig = np.full(nb, np.nan)
    for k in range(nb):
        vals = d[edges[k]:edges[k + 1]]
        vals = vals[np.isfinite(vals)]
        if vals.size:
            sig[k] = float(np.median(vals)) / ABS_NORMAL_Q50
    if np.isnan(sig).all():
        return np.full(n, max(floor, 0.0))
    sig = np.where(np.isnan(sig), np.nanmedian(sig), sig)
    if nb >= 3:
        pad = np.concatenate([[sig[0]], sig, [sig[-1]]])
        sig = np.max(np.stack([pad[:-2], pad[1:-1], pad[2:]]), axis=0)
    centres = 0.5 * (edges[:-1] + edges[1:]) - 0.5
    out = np.interp(np.arange(n), centres, sig)
    return np.maximum(out, floor)
