"""numpy's summation order in compiled code: :func:`pairwise_sum` is ``numpy.sum`` of a float64
array to the bit, for compiled stages whose outputs must equal numpy's (the burr areas, a dense
contour's length). Public, so that every compiled module uses this one copy.
"""
import numpy as np
from numba import njit

__all__ = ["pairwise_sum"]

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_JIT)
def _block(a, start, n):
    """numpy's ``pairwise_sum`` of a block of <= 128 values: eight interleaved partial sums."""
    if n < 8:
        res = 0.0
        for i in range(n):
            res += a[start + i]
        return res
    r0 = a[start]
    r1 = a[start + 1]
    r2 = a[start + 2]
    r3 = a[start + 3]
    r4 = a[start + 4]
    r5 = a[start + 5]
    r6 = a[start + 6]
    r7 = a[start + 7]
    i = 8
    stop = n - (n % 8)
    while i < stop:
        b = start + i
        r0 += a[b]
        r1 += a[b + 1]
        r2 += a[b + 2]
        r3 += a[b + 3]
        r4 += a[b + 4]
        r5 += a[b + 5]
        r6 += a[b + 6]
        r7 += a[b + 7]
        i += 8
    res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
    while i < n:
        res += a[start + i]
        i += 1
    return res


@njit(**_JIT)
def pairwise_sum(a, n):
    """``numpy.sum`` of ``a[:n]`` (float64, contiguous) in numpy's own order, so the result is
    numpy's to the bit (``tests/test_burrs.py`` checks it against ``numpy.sum``): pairwise, a
    range of more than 128 values the sum of its two halves (the first a multiple of 8 long),
    blocks of <= 128 by :func:`_block`. The recursion runs on an explicit stack (numba's disk
    cache does not load recursive functions safely)."""
    if n <= 128:
        return _block(a, 0, n)
    starts = np.empty(128, np.int64)
    sizes = np.empty(128, np.int64)
    phase = np.empty(128, np.int64)
    vals = np.empty(128)
    top = 1
    starts[0] = 0
    sizes[0] = n
    phase[0] = 0
    nv = 0
    while top > 0:
        s = starts[top - 1]
        m = sizes[top - 1]
        if m <= 128:
            vals[nv] = _block(a, s, m)
            nv += 1
            top -= 1
            continue
        n2 = m // 2
        n2 -= n2 % 8
        ph = phase[top - 1]
        if ph == 2:
            vals[nv - 2] = vals[nv - 2] + vals[nv - 1]
            nv -= 1
            top -= 1
            continue
        phase[top - 1] = ph + 1
        starts[top] = s if ph == 0 else s + n2
        sizes[top] = n2 if ph == 0 else m - n2
        phase[top] = 0
        top += 1
    return vals[0]
