"""Compiled steps of :mod:`deburr_lab.burrs` (numba, cached on disk); imported by ``burrs`` only.

What they compute, for a batch of profiles whose oriented distances are packed row by row (profile
``i``'s valid points in ``[:nv[i]]``, in profile order):

- :func:`burr_stage`: per profile the robust noise scale (``1.4826 * MAD`` of the inliers'
  finite distances, of all finite distances when there is no inlier; the medians exactly
  ``numpy.median``'s), epsilon (``k * max(sigma, precision)``, or the user's value), the chains of
  points above epsilon (gaps of up to ``max_gap`` points below it merged), the burr and spike
  flags of their points, the longest run of consecutive exceedances in a burr chain, and one row
  per burr chain (first and last point, its exceedances, x range, height);
- :func:`segment_areas`: each burr chain's cross-section area, the trapezoid rule over the arc
  length of the foot points, with numpy's summation order (so the areas are ``numpy``'s to the
  bit).

Flags per point (``uint8``): bit 0 inlier of the fit (input), bit 1 burr, bit 2 spike (outputs).
"""
import math
from collections import namedtuple

import numpy as np
from numba import njit

from deburr_lab.numeric import pairwise_sum

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

INLIER = 1
BURR = 2
SPIKE = 4

# Columns of the per-profile integer statistics and of the chain tables.
S_LONGEST, S_BURRS, S_EXCEED, S_SPIKES = 0, 1, 2, 3
C_PROFILE, C_FIRST, C_LAST, C_COUNT = 0, 1, 2, 3
F_XSTART, F_XEND, F_HEIGHT = 0, 1, 2

#: The batch: ``d`` (N, M) oriented distances, ``x`` (N, M) the points' x, ``nv`` (N,) points per
#: profile, ``flags`` (N, M) uint8, ``eps`` (N,) the user's epsilon (NaN: automatic).
BurrBatch = namedtuple("BurrBatch", ["d", "x", "nv", "flags", "eps"])
#: The outputs: ``eps``, ``sigma`` (N,) float; ``stats`` (N, 4) int64 (longest run, burr chains,
#: points above epsilon, spike points); ``chain_i`` (C, 4) int64 (profile, first, last,
#: exceedances) and ``chain_f`` (C, 3) float (x start, x end, height) of the burr chains.
BurrOut = namedtuple("BurrOut", ["eps", "sigma", "stats", "chain_i", "chain_f"])
#: The rules: ``k`` (epsilon = k sigma), ``precision`` (the sigma floor, mm), ``max_gap``,
#: ``min_points``, ``mad_to_sigma`` (MAD -> sigma of normal noise).
BurrRules = namedtuple("BurrRules", ["k", "precision", "max_gap", "min_points", "mad_to_sigma"])


# ------------------------------------------------------------------ exact median, branch-free
@njit(**_JIT)
def _kth(vals, n, k, centre, s1, s2):
    """k-th smallest (0-based) of ``w = |vals[:n] - centre|`` (``centre`` NaN: of ``vals``
    itself); ``vals`` is kept, ``s1`` and ``s2`` are scratch.

    Quickselect whose partition has no data-dependent branch (each value is written to both
    ends, the pointers advance by the comparison's result): profile residuals are noise, so a
    branching partition mispredicts about every other point (~3x slower). The first pass reads
    ``vals`` (taking ``|v - centre|`` on the fly), the others alternate between the scratch
    arrays.
    """
    absdev = centre == centre
    src = vals
    dst = s1
    lo = 0
    hi = n
    first = True
    while hi - lo > 16:
        x = src[lo]
        y = src[(lo + hi) >> 1]
        z = src[hi - 1]
        if first and absdev:
            x = abs(x - centre)
            y = abs(y - centre)
            z = abs(z - centre)
        p = max(min(x, y), min(max(x, y), z))      # median of three
        left = lo
        right = hi - 1
        if first and absdev:
            for j in range(lo, hi):
                v = abs(src[j] - centre)
                b = 1 if v < p else 0
                dst[left] = v
                dst[right] = v
                left += b
                right -= 1 - b
        else:
            for j in range(lo, hi):
                v = src[j]
                b = 1 if v < p else 0
                dst[left] = v
                dst[right] = v
                left += b
                right -= 1 - b
        first = False
        other = s2 if dst is s1 else s1
        if left == lo:
            # nothing below the pivot (it is the minimum): split off the values equal to it
            right = hi - 1
            for j in range(lo, hi):
                v = dst[j]
                b = 1 if v <= p else 0
                other[left] = v
                other[right] = v
                left += b
                right -= 1 - b
            if k < left:
                return p
            lo = left
            src = other
            dst = s2 if other is s1 else s1
            continue
        if k < left:
            hi = left
        else:
            lo = left
        src = dst
        dst = other
    if first:
        for j in range(lo, hi):
            s1[j] = abs(vals[j] - centre) if absdev else vals[j]
        src = s1
    # insertion sort of the rest
    for i in range(lo + 1, hi):
        v = src[i]
        j = i - 1
        while j >= lo and src[j] > v:
            src[j + 1] = src[j]
            j -= 1
        src[j + 1] = v
    return src[k]


# Buckets of the histogram selection (the bucket of the wanted rank holds ~1 % of the residuals).
_NB = 256


@njit(**_JIT)
def _bucket_kth(vals, n, centre, absdev, ids, bucket, r, scratch):
    """r-th smallest value of histogram bucket ``bucket`` (``ids``: each value's bucket;
    branch-free compaction, then :func:`_kth` on the few values collected); ``scratch`` three
    arrays of >= n."""
    s1, s2, s3 = scratch
    m = 0
    for j in range(n):
        s1[m] = abs(vals[j] - centre) if absdev else vals[j]
        m += 1 if ids[j] == bucket else 0
    return _kth(s1, m, r, math.nan, s2, s3)


@njit(**_JIT)
def _median(vals, n, centre, lo, hi, s1, s2):
    """``np.median(w)`` exactly for ``w = |vals[:n] - centre|`` (``centre`` NaN: ``vals[:n]``),
    given bounds ``lo <= w <= hi``: the middle value, or the mean of the two middle values as
    ``(a + b) / 2``.

    Histogram selection: [lo, hi] in ``_NB`` equal buckets (``int((w - lo) * inv)`` is
    monotone in w, so bucket order is value order), the counts give the bucket of each middle
    rank and its rank inside, and only that bucket's values are selected from. Two passes over
    the values without data-dependent branches (a quickselect's partition mispredicts on noise).
    ``vals`` is kept; ``s1`` and ``s2`` (>= n) are scratch.
    """
    absdev = centre == centre
    half = n >> 1
    ka = half if n & 1 else half - 1
    kb = half
    if not hi > lo:
        return lo
    inv = _NB / (hi - lo)
    if not math.isfinite(inv):
        # a range too narrow for the bucket scale: plain selection
        for j in range(n):
            s1[j] = abs(vals[j] - centre) if absdev else vals[j]
        s3 = np.empty(n)
        a = _kth(s1, n, ka, math.nan, s2, s3)
        b = a if kb == ka else _kth(s1, n, kb, math.nan, s2, s3)
        return a if kb == ka else (a + b) / 2
    # four interleaved histograms: noise puts runs of values into the same bucket, and one
    # counter would make every increment wait for the previous one's store
    c4 = np.zeros(4 * _NB, np.int64)
    ids = np.empty(n, np.uint8)
    n4 = n & ~3
    if absdev:
        for j in range(0, n4, 4):
            for q in range(4):
                b = min(int((abs(vals[j + q] - centre) - lo) * inv), _NB - 1)
                ids[j + q] = b
                c4[q * _NB + b] += 1
    else:
        for j in range(0, n4, 4):
            for q in range(4):
                b = min(int((vals[j + q] - lo) * inv), _NB - 1)
                ids[j + q] = b
                c4[q * _NB + b] += 1
    for j in range(n4, n):
        v = abs(vals[j] - centre) if absdev else vals[j]
        b = min(int((v - lo) * inv), _NB - 1)
        ids[j] = b
        c4[b] += 1
    counts = np.empty(_NB, np.int64)
    for b in range(_NB):
        counts[b] = c4[b] + c4[_NB + b] + c4[2 * _NB + b] + c4[3 * _NB + b]
    ba = -1
    bb = -1
    below_a = 0
    below_b = 0
    cum = 0
    for b in range(_NB):
        c = counts[b]
        if ba < 0 and ka < cum + c:
            ba = b
            below_a = cum
        if kb < cum + c:
            bb = b
            below_b = cum
            break
        cum += c
    s3 = np.empty(n)
    a = _bucket_kth(vals, n, centre, absdev, ids, ba, ka - below_a, (s1, s2, s3))
    if kb == ka:
        return a
    if bb == ba:
        b = _kth(s1, int(counts[ba]), kb - below_b, math.nan, s2, s3)
    else:
        b = _bucket_kth(vals, n, centre, absdev, ids, bb, kb - below_b, (s1, s2, s3))
    return (a + b) / 2



# ------------------------------------------------------------------ noise scale
@njit(**_JIT)
def _robust_scale(d, flags, nv, mad_to_sigma, tmp, s1, s2):
    """``mad_to_sigma * median(|r - median(r)|)`` of the finite distances of the inliers among
    ``d[:nv]`` (of every finite distance when no point is an inlier); 0.0 when there are none.

    The finite values are compacted into ``tmp`` without a branch; both medians are exact.
    """
    nt = 0
    n_inl = 0
    lo = math.inf
    hi = -math.inf
    for j in range(nv):
        dj = d[j]
        inl = (flags[j] & INLIER) != 0
        n_inl += 1 if inl else 0
        tmp[nt] = dj
        keep = inl and math.isfinite(dj)
        nt += 1 if keep else 0
        lo = min(lo, dj if keep else math.inf)
        hi = max(hi, dj if keep else -math.inf)
    if n_inl == 0:
        for j in range(nv):
            dj = d[j]
            tmp[nt] = dj
            keep = math.isfinite(dj)
            nt += 1 if keep else 0
            lo = min(lo, dj if keep else math.inf)
            hi = max(hi, dj if keep else -math.inf)
    if nt == 0:
        return 0.0
    med = _median(tmp, nt, math.nan, lo, hi, s1, s2)
    # |d - med| lies in [0, max(med - lo, hi - med)] (rounded up a little: any upper bound
    # serves, and the rounding of |d - med| may exceed the exact difference by an ulp)
    top = max(med - lo, hi - med)
    return mad_to_sigma * _median(tmp, nt, med, 0.0, top + abs(top) * 1e-12 + 5e-324,
                                      s1, s2)


# ------------------------------------------------------------------ chains
@njit(**_JIT)
def _chains(batch, i, eps, rules, out, c0):
    """The chains of points above ``eps`` among profile ``i``'s distances (gaps of <=
    ``rules.max_gap`` points below it merged): their points flagged burr (chains of >=
    ``rules.min_points`` exceedances) or spike, each burr chain a row ``c0, c0 + 1, ...`` of the
    chain tables (rows beyond their size are counted, not written). Returns (longest run in a
    burr chain, burr chains, exceedances, spike points)."""
    d = batch.d[i]
    x = batch.x[i]
    flags = batch.flags[i]
    nv = batch.nv[i]
    max_gap = rules.max_gap
    min_points = rules.min_points
    longest = 0
    n_burrs = 0
    n_exceed = 0
    n_spikes = 0
    cap = out.chain_i.shape[0]
    j = 0
    while j < nv:
        # blocks of 8 points without an exceedance are skipped with one test
        while j + 8 <= nv and not ((d[j] > eps) | (d[j + 1] > eps) | (d[j + 2] > eps)
                                   | (d[j + 3] > eps) | (d[j + 4] > eps) | (d[j + 5] > eps)
                                   | (d[j + 6] > eps) | (d[j + 7] > eps)):
            j += 8
        if j >= nv:
            break
        if not d[j] > eps:
            j += 1
            continue
        first = j
        last = j
        count = 1
        jj = j + 1
        while jj < nv:
            if d[jj] > eps:
                if jj - last > max_gap + 1:
                    break
                last = jj
                count += 1
            jj += 1
        n_exceed += count
        if count >= min_points:
            run = 0
            xlo = math.inf
            xhi = -math.inf
            top = -math.inf
            for q in range(first, last + 1):
                v = d[q]
                top = max(top, v)
                if v > eps:
                    flags[q] |= BURR
                    xlo = min(xlo, x[q])
                    xhi = max(xhi, x[q])
                    run += 1
                    if run > longest:
                        longest = run
                else:
                    run = 0
            row = c0 + n_burrs
            if row < cap:
                out.chain_i[row, C_PROFILE] = i
                out.chain_i[row, C_FIRST] = first
                out.chain_i[row, C_LAST] = last
                out.chain_i[row, C_COUNT] = count
                out.chain_f[row, F_XSTART] = xlo
                out.chain_f[row, F_XEND] = xhi
                out.chain_f[row, F_HEIGHT] = top
            n_burrs += 1
        else:
            for q in range(first, last + 1):
                if d[q] > eps:
                    flags[q] |= SPIKE
            n_spikes += count
        j = last + 1
    return longest, n_burrs, n_exceed, n_spikes


@njit(**_JIT)
def burr_stage(batch, rules, out):
    """Noise scale, epsilon, chains and flags of every profile of ``batch`` (see the module
    docstring); ``out.chain_*`` get the burr chains in profile order. Returns the number of burr
    chains (larger than the tables' rows when they were too small: call again with more)."""
    n = batch.d.shape[0]
    m = batch.d.shape[1]
    tmp = np.empty(m + 1)
    s1 = np.empty(m + 1)
    s2 = np.empty(m + 1)
    k = rules.k
    precision = rules.precision
    total = 0
    for i in range(n):
        nv = batch.nv[i]
        d = batch.d[i]
        flags = batch.flags[i]
        for j in range(nv):
            flags[j] &= INLIER
        sigma = _robust_scale(d, flags, nv, rules.mad_to_sigma, tmp, s1, s2)
        e = batch.eps[i]
        if e != e:
            e = k * (sigma if not precision > sigma else precision)
        out.eps[i] = e
        out.sigma[i] = sigma
        lg, nb, ne, ns = _chains(batch, i, e, rules, out, total)
        out.stats[i, S_LONGEST] = lg
        out.stats[i, S_BURRS] = nb
        out.stats[i, S_EXCEED] = ne
        out.stats[i, S_SPIKES] = ns
        total += nb
    return total


# ------------------------------------------------------------------ areas
@njit(**_JIT)
def segment_areas(d, chain_i, rows, feet, area):
    """``area[k]``: the cross-section of burr chain ``rows[k]`` between its points and the
    nominal contour: ``sum(0.5 (h[q] + h[q+1]) ds[q])`` over the chain, ``h = max(d, 0)``, ``ds``
    the steps of the cumulative arc length of its points' foot points (numpy's ``cumsum``,
    ``diff`` and ``sum`` in their own order); 0 for a one-point chain. ``feet`` holds the foot
    points of the chains ``rows`` one after the other (``first .. last`` of each)."""
    m = d.shape[1]
    s = np.empty(m + 1)
    terms = np.empty(m + 1)
    at = 0
    for k in range(rows.shape[0]):
        c = rows[k]
        i = chain_i[c, C_PROFILE]
        first = chain_i[c, C_FIRST]
        n = chain_i[c, C_LAST] - first + 1
        if n < 2:
            area[k] = 0.0
            at += n
            continue
        s[0] = 0.0
        acc = 0.0
        for q in range(n - 1):
            acc += math.hypot(feet[at + q + 1, 0] - feet[at + q, 0],
                              feet[at + q + 1, 1] - feet[at + q, 1])
            s[q + 1] = acc
        for q in range(n - 1):
            h0 = max(d[i, first + q], 0.0)
            h1 = max(d[i, first + q + 1], 0.0)
            terms[q] = 0.5 * (h1 + h0) * (s[q + 1] - s[q])
        area[k] = pairwise_sum(terms, n - 1)
        at += n
