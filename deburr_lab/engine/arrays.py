"""A scan's results as the arrays of ``scan --npz`` (``(N, M)`` inlier, burr, distance plus
per-profile model, r2, epsilon, iterations, burr test).
"""
from __future__ import annotations


def results_to_arrays(scan, results):
    import numpy as np

    n, m = scan.z.shape
    inlier = np.zeros((n, m), dtype=bool)
    burr = np.zeros((n, m), dtype=bool)
    distance = np.full((n, m), np.nan)
    model = np.full(n, "", dtype="<U12")
    r2, eps, pvalue = (np.full(n, np.nan) for _ in range(3))
    iterations = np.zeros(n, dtype=np.int64)
    present = np.zeros(n, dtype=bool)
    n_burrs = np.zeros(n, dtype=np.int64)
    for i, r in enumerate(results):
        if not hasattr(r, "burrs"):
            continue
        k = r.n_points
        inlier[i, :k] = r.inlier
        burr[i, :k] = r.burrs.mask
        distance[i, :k] = np.round(r.burrs.distance, 6)
        model[i] = r.model_name
        r2[i], eps[i], pvalue[i] = r.r2, r.burrs.eps, r.burrs.test.pvalue
        iterations[i] = r.iterations
        present[i] = r.burr_present
        n_burrs[i] = len(r.burrs.segments)
    return {"profile": np.asarray(scan.ids, dtype=np.int64), "inlier": inlier, "burr": burr,
            "distance_mm": distance, "model": model, "r2": r2, "eps_mm": eps,
            "iterations": iterations, "burr_present": present, "pvalue": pvalue,
            "n_burrs": n_burrs}
