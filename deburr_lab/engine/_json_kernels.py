"""Compiled JSON numbers (numba, cached on disk); imported by :mod:`deburr_lab.engine.serialize` only.

:func:`write_mm` writes a list of lengths exactly as ``json.dumps([round(v, 6) for v in values])``
does (``null`` for NaN): Python's ``round(v, 6)`` is the double nearest the *exact* decimal
rounding (half to even) of ``v`` to 6 places, and ``repr`` of that double is the shortest decimal
that reads back to it - for ``|v| < 4e9`` the digits of that rounding itself (two multiples of
1e-6 are further apart than the double's spacing), with Python's layout: ``1.5``, ``2.0``,
``-0.0``, ``0.000123``, ``1.2e-05`` (values below 1e-4 in exponent form). The exact rounding
needs the product ``v * 1e6`` beyond float64: its rounding error comes from Dekker's
error-free product (1e6 has 14 significant bits, so the split products are exact).
``tests/test_serialize.py`` holds it against Python on ties, signed zeros and random values.
"""
import math

import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

SCALE = 1e6                     # 6 decimals (engine.results.MM_DIGITS)
# Beyond this |v| the fast rule does not hold (or an int64 would overflow): the caller's Python.
LIMIT = 4e9
_SPLIT = 134217729.0            # 2**27 + 1 (Veltkamp's split of a float64)
_COMMA = 44
_MINUS = 45
_DOT = 46
_ZERO = 48
_NULL = np.frombuffer(b"null", dtype=np.uint8)


@njit(**_JIT)
def _micro(v):
    """``round(v * 1e6)`` of the exact product, ties to even (Python's ``round(v, 6) * 1e6``)."""
    p = v * SCALE
    c = _SPLIT * v
    hi = c - (c - v)
    lo = v - hi
    err = (hi * SCALE - p) + lo * SCALE         # v * 1e6 == p + err exactly
    k = np.rint(p)
    f = p - k
    if f == 0.5 and err > 0.0:
        k += 1.0
    elif f == -0.5 and err < 0.0:
        k -= 1.0
    return int(k)


@njit(**_JIT)
def _digits(k, buf):
    """Decimal digits of ``k >= 0`` into ``buf`` (most significant first); their count."""
    n = 0
    while True:
        buf[n] = _ZERO + k % 10
        k //= 10
        n += 1
        if k == 0:
            break
    for a in range(n // 2):
        t = buf[a]
        buf[a] = buf[n - 1 - a]
        buf[n - 1 - a] = t
    return n


@njit(**_JIT)
def _write_one(v, out, pos, buf):
    """``repr(round(v, 6))`` (or ``null``) at ``out[pos:]``; the position after it."""
    if v != v:
        for q in range(4):
            out[pos + q] = _NULL[q]
        return pos + 4
    k = _micro(v)
    if k < 0 or (k == 0 and math.copysign(1.0, v) < 0.0):
        out[pos] = _MINUS
        pos += 1
        k = -k
    nd = _digits(k, buf)
    if k == 0:
        out[pos] = _ZERO
        out[pos + 1] = _DOT
        out[pos + 2] = _ZERO
        return pos + 3
    # significant digits without the trailing zeros
    ns = nd
    while ns > 1 and buf[ns - 1] == _ZERO:
        ns -= 1
    decpt = nd - 6              # digits before the decimal point
    if decpt - 1 < -4:          # below 1e-4: exponent form, d[.ddd]e-0X
        out[pos] = buf[0]
        pos += 1
        if ns > 1:
            out[pos] = _DOT
            pos += 1
            for q in range(1, ns):
                out[pos] = buf[q]
                pos += 1
        e = -(decpt - 1)
        out[pos] = 101          # 'e'
        out[pos + 1] = _MINUS
        out[pos + 2] = _ZERO + e // 10
        out[pos + 3] = _ZERO + e % 10
        return pos + 4
    if decpt <= 0:              # 0.000ddd
        out[pos] = _ZERO
        out[pos + 1] = _DOT
        pos += 2
        for _ in range(-decpt):
            out[pos] = _ZERO
            pos += 1
        for q in range(ns):
            out[pos] = buf[q]
            pos += 1
        return pos
    for q in range(decpt):      # the integer part (digits or zeros past the significant ones)
        out[pos] = buf[q] if q < nd else _ZERO
        pos += 1
    out[pos] = _DOT
    pos += 1
    if ns <= decpt:
        out[pos] = _ZERO
        return pos + 1
    for q in range(decpt, ns):
        out[pos] = buf[q]
        pos += 1
    return pos


@njit(**_JIT)
def write_mm(values, out, pos, width):
    """``values`` (n,) or (n, width) as JSON at ``out[pos:]`` - ``v,v,...`` for ``width == 0``,
    ``[v,v,v,v],[...]`` for rows - each ``repr(round(v, 6))`` or ``null``; the end position, or
    -1 when a value is beyond :data:`LIMIT` (the caller formats it in Python)."""
    buf = np.empty(24, np.uint8)
    flat = values.ravel()
    n = flat.shape[0]
    for j in range(n):
        v = flat[j]
        if v == v and not abs(v) < LIMIT:
            return -1
    if width == 0:
        for j in range(n):
            if j:
                out[pos] = _COMMA
                pos += 1
            pos = _write_one(flat[j], out, pos, buf)
        return pos
    rows = n // width
    for r in range(rows):
        if r:
            out[pos] = _COMMA
            pos += 1
        out[pos] = 91           # '['
        pos += 1
        for c in range(width):
            if c:
                out[pos] = _COMMA
                pos += 1
            pos = _write_one(flat[r * width + c], out, pos, buf)
        out[pos] = 93           # ']'
        pos += 1
    return pos


@njit(**_JIT)
def write_flags(mask, out, pos):
    """A bool row as JSON ``0,1,...`` at ``out[pos:]``; the end position."""
    for j in range(mask.shape[0]):
        if j:
            out[pos] = _COMMA
            pos += 1
        out[pos] = _ZERO + (1 if mask[j] else 0)
        pos += 1
    return pos


@njit(**_JIT)
def round_mm(values, out):
    """``out[j] = round(values[j], 6)`` as Python rounds (the double nearest the exact decimal
    rounding, half to even; -0.0 for a negative value that rounds to zero); NaN stays NaN.
    Returns False when a value is beyond :data:`LIMIT` (the caller rounds in Python)."""
    flat = values.ravel()
    res = out.ravel()
    for j in range(flat.shape[0]):
        v = flat[j]
        if v != v:
            res[j] = v
            continue
        if not abs(v) < LIMIT:
            return False
        k = _micro(v)
        r = k / SCALE
        res[j] = math.copysign(0.0, v) if k == 0 else r
    return True
