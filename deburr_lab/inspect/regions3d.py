"""Burr points joined into 3D burrs, across profiles, with their size.

Burr points closer than ``link_pitch`` scan pitches are joined (a radius graph in 3D, for
grids and clouds alike: a burr on an edge oblique to the laser line is seen by each profile in a
few points, columns away from the previous profile's). A candidate region that runs on, without a
height jump, into points the reference does not explain (a table, a fixture clamped to the
part) is background, not burr. A burr along an edge over 200 profiles is one region.
"""
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from deburr_lab.inspect.settings import DEFAULT

__all__ = ["BURR_COLUMNS", "label_burrs", "measure_burrs"]

#: Columns of ``burrs.csv`` (issue 14, exact).
BURR_COLUMNS = ("burr_id", "n_points", "x", "y", "z", "length_mm", "max_height_mm",
                "mean_height_mm", "area_mm2", "volume_mm3", "region")


def label_burrs(sp, cand, unmatched, settings=DEFAULT, link=None):
    """Join burr candidates into regions.

    Parameters
    ----------
    sp : ScanPoints
    cand : (K,) bool
        Burr candidates (matched, beyond epsilon).
    unmatched : (K,) bool
        Valid points with no reference surface within ``max_distance``.
    link : (K,) bool, optional
        Points that join candidates without being burr themselves (hysteresis, as Canny's
        edges: a low bead's crest dips below epsilon for a few profiles in the noise, and
        without them a 0.05 mm bead over 120 profiles of idler_riser.STL fell into 32 pieces).

    Returns
    -------
    label : (K,) int64
        Region of each candidate, 0-based in order of first point; -1 for the rest (and for
        regions dropped as spikes or as background).
    background : (K,) bool
        Candidates dropped because their region runs on into unexplained points.
    """
    k = len(sp)
    label = np.full(k, -1, np.int64)
    background = np.zeros(k, bool)
    if not cand.any():
        return label, background
    idx = np.flatnonzero(cand if link is None else cand | link)
    pts = sp.points[idx]
    # 3D neighbours, not grid ones: a burr along an edge oblique to the laser line is hit by
    # each profile in a few points, several columns from the previous profile's
    pairs = cKDTree(pts).query_pairs(settings.link_pitch * sp.pitch, output_type="ndarray")
    g = coo_matrix((np.ones(len(pairs), bool), (pairs[:, 0], pairs[:, 1])),
                   shape=(len(idx), len(idx)))
    _, comp = connected_components(g, directed=False)
    raw = np.zeros(k, np.int64)
    raw[idx] = comp + 1
    raw = np.where(cand, raw, 0)        # link points join regions, they are not burr
    if sp.grid:
        # background: a region with an unexplained 4-neighbour at a similar height
        n, m = sp.shape
        lab = np.zeros((n, m), np.int64)
        lab[sp.row, sp.col] = raw
        z = np.full((n, m), np.nan)
        z[sp.row, sp.col] = sp.points[:, 2]
        um = np.zeros((n, m), bool)
        um[sp.row[unmatched], sp.col[unmatched]] = True
        touch = set()
        for sl_a, sl_b in (((slice(None), slice(0, -1)), (slice(None), slice(1, None))),
                           ((slice(0, -1), slice(None)), (slice(1, None), slice(None)))):
            for a, b in ((sl_a, sl_b), (sl_b, sl_a)):
                with np.errstate(invalid="ignore"):
                    hit = (lab[a] > 0) & um[b] & (np.abs(z[a] - z[b]) < settings.segment_jump)
                touch.update(np.unique(lab[a][hit]).tolist())
        if touch:
            bg = np.isin(raw, np.array(sorted(touch))) & cand
            background[bg] = True
            raw = np.where(bg, 0, raw)
    sizes = np.bincount(raw[raw > 0]) if (raw > 0).any() else np.zeros(1, int)
    good = np.flatnonzero(sizes >= settings.min_burr_points)
    good = good[good > 0]
    # ids in order of each region's first point (the scan's own order): repeatable
    first = np.array([np.flatnonzero(raw == g)[0] for g in good], dtype=np.int64)
    order = good[np.argsort(first, kind="stable")]
    remap = np.full(int(raw.max()) + 1, -1, np.int64)
    remap[order] = np.arange(len(order))
    label = np.where(raw > 0, remap[raw], -1)
    return label, background


def measure_burrs(label, points_ref, deviation, row, area, region):
    """One dict per burr with :data:`BURR_COLUMNS` keys.

    Parameters
    ----------
    label : (K,) int64
        Burr id of each point (-1 none), ids 0..B-1.
    points_ref : (K, 3) float
        Points in the reference frame.
    deviation : (K,) float
        Height above the nominal, mm.
    row : (K,) int64
        Profile of each point.
    area : (K,) float
        Surface area each point stands for, mm^2.
    region : (K,) int64

    Returns
    -------
    list of dict
        ``length_mm``: the larger of the region's extent along its main axis and the length of
        the line through its per-profile centroids (an edge burr seen by many profiles, or one
        running along a profile); ``max_height_mm``: the 95th percentile of the heights (the
        maximum for fewer than 20 points); ``mean_height_mm``: the mean crest; ``area_mm2`` and ``volume_mm3``: the footprint on the nominal
        surface and the volume above it.
    """
    rows = []
    n_b = int(label.max()) + 1 if (label >= 0).any() else 0
    order = np.argsort(label, kind="stable")
    lab_sorted = label[order]
    starts = np.searchsorted(lab_sorted, np.arange(n_b + 1))
    for b in range(n_b):
        i = order[starts[b]:starts[b + 1]]
        p, h, r = points_ref[i], deviation[i], row[i]
        c = p.mean(0)
        ext = 0.0
        if len(p) >= 2:
            _, _, vt = np.linalg.svd(p - c, full_matrices=False)
            u = (p - c) @ vt[0]
            ext = float(u.max() - u.min())
        ur, inv = np.unique(r, return_inverse=True)
        crest = np.full(len(ur), -np.inf)
        np.maximum.at(crest, inv, h)
        cx = np.stack([np.bincount(inv, p[:, d]) for d in range(3)], 1) / \
            np.bincount(inv)[:, None]
        poly = float(np.linalg.norm(np.diff(cx, axis=0), axis=1).sum()) if len(ur) > 1 else 0.0
        # the maximum of thousands of noisy points sits ~3.5 sigma above the burr (the luckiest
        # sample): the 95th percentile of its heights lies on the top of a flat or rounded burr
        # (measured on the simulated beads: 0.05 / 0.3 / 1 mm within 2.4 %, the maximum 5 %)
        top = float(np.percentile(h, 95)) if len(h) >= 20 else float(h.max())
        reg = region[i]
        reg_major = int(np.bincount(reg - reg.min()).argmax() + reg.min()) if len(reg) else -1
        rows.append({"burr_id": b, "n_points": int(len(i)), "x": float(c[0]), "y": float(c[1]),
                     "z": float(c[2]), "length_mm": max(ext, poly),
                     "max_height_mm": top, "mean_height_mm": float(crest.mean()),
                     "area_mm2": float(area[i].sum()),
                     "volume_mm3": float(np.sum(area[i] * np.maximum(h, 0.0))),
                     "region": reg_major})
    return rows
