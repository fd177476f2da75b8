"""The numbers of a command's closing line, read from what the command writes.

Each function reads an output contract (the per-profile JSON objects, the ``scan --npz`` arrays,
a plan result's region summaries), never the engine's internals, so the line stays right while
the engine behind the commands changes. A profile counts as *fitted* when it got a model (a
plan profile: when at least one of its regions did); burrs are burr segments.
"""
from __future__ import annotations

import numpy as np

from deburr_lab.progress import Summary

__all__ = ['of_profile_dicts', 'of_arrays', 'of_plan']


def _finish(n_profiles, n_fitted, heights, seconds):
    heights = [float(h) for h in heights if h is not None and np.isfinite(h)]
    return Summary(int(n_profiles), int(n_fitted), len(heights),
                   max(heights) if heights else float("nan"), float(seconds))


def _fitted(profile):
    regions = profile.get("regions")
    if regions is not None:
        return any(r.get("error") is None for r in regions)
    return profile.get("model") is not None and profile.get("error") is None


def of_profile_dicts(profiles, seconds):
    """Summary of per-profile JSON objects (``profile``, ``scan --json``, plans too)."""
    profiles = list(profiles)
    heights = [b.get("height_mm") for p in profiles for b in p.get("burrs", ())]
    return _finish(len(profiles), sum(map(_fitted, profiles)), heights, seconds)


def of_arrays(arrays, seconds):
    """Summary of ``scan --npz`` arrays: fitted = a model name; burr heights = the largest
    distance of each burr run (a run of burr points in a profile, as ``n_burrs`` counts)."""
    model = np.asarray(arrays["model"]).astype(str)
    if "region_model" in arrays:
        fitted = (np.asarray(arrays["region_model"]).astype(str) != "").any(axis=1)
    else:
        fitted = model != ""
    burr = np.asarray(arrays["burr"], dtype=bool)
    distance = np.asarray(arrays["distance_mm"], dtype=float)
    heights = []
    for row, d in zip(burr, distance):
        if not row.any():
            continue
        edges = np.flatnonzero(np.diff(np.concatenate(([0], row.astype(np.int8), [0]))))
        heights += [float(np.nanmax(d[a:b])) for a, b in zip(edges[::2], edges[1::2])]
    if "n_burrs" in arrays:
        # the engine's own segment count (segments bridge dropout gaps that split a run)
        counts = np.asarray(arrays["n_burrs"], dtype=np.int64)
        top = max(heights) if heights else float("nan")
        return Summary(len(model), int(fitted.sum()), int(counts.sum()), top, float(seconds))
    return _finish(len(model), fitted.sum(), heights, seconds)


def of_plan(result, seconds):
    """Summary of a :class:`deburr_lab.plan.fit.ScanPlanResult` (its region summaries)."""
    heights, fitted = [], 0
    for profile in result.profiles:
        ok = [r for r in profile.regions if r.ok]
        fitted += bool(ok)
        heights += [b["height_mm"] for r in ok for b in r.summary["burrs"]]
    return _finish(len(result.profiles), fitted, heights, seconds)
