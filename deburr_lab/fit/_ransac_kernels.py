"""Compiled MSAC/RANSAC loops for the hot model families (line, polynomial, circle).

Private to :mod:`deburr_lab.ransac` (and the compiled corner and scan paths that call ``run``),
imported on first use, so that importing the public module stays cheap for the families that run
on the numpy path.

``run`` takes and returns models in absolute parameters; inside, everything works in *working
coordinates*: a centre ``(cx, cz)`` is subtracted (the first point; for polynomials the middle of
the end points' x) and, for polynomials, x is scaled to ``u = (x - cx) / s`` with ``u`` in
about [-1, 1]. Working parameter vectors:

- line (family 0): ``(a, b, c)`` with ``a X + b Z = c`` and ``a**2 + b**2 = 1``.
- polynomial (family 1): ``(c0, ..., cd)`` with ``Z = sum c_k u**k``.
- circle (family 2): ``(xc, zc, r)``.

Distances: line exact; circle exact (``|d - r|``); polynomial the first-order orthogonal distance
``v / sqrt(1 + (dz/dx)**2)`` with ``v`` the vertical residual (error ~ v**2 * curvature, far below
the noise at the thresholds used).

Where the time goes (3,200 points): a hypothesis is scored by one branch-free pass over float32
copies of the working coordinates (:func:`_cost32`: the truncated cost only, 8 points per AVX
instruction; ~0.2 us for a line, ~0.6 us for a circle, ~1 us for a polynomial of any degree up to
6, evaluated as a zero-padded sextic so the loop has no inner loop), which also counts the
inliers (t_max); a 256-point pre-test rejects most bad hypotheses before it. The float64 pass with
the inlier mask and the least-squares sums (:func:`_score_mask`) runs for the refits of the
final local optimisation. Its first step from a rough model (a minimal sample's winner, a
previous section's model) takes the float32 mask instead
(:func:`_score_rough`, a quarter of the time): only that step's refit is scored in float64.
Divisions use numpy's error model (no ZeroDivisionError check per point, which blocks
vectorisation). float32 keeps ~1e-7 of the coordinates: < 5 nm over a 40 mm profile, far below
the 3 um threshold floor.

Tracking (:func:`run_track`) prefetches the next section while it fits this one (:func:`_pf`),
so that its first pass reads mostly from L2 instead of memory.

Random numbers come from a splitmix64 generator in the kernel (seeding numba's Mersenne Twister
cost 1 us a call), seeded from the caller's ``numpy.random.Generator``: same seed, same samples.
"""
import math
from collections import namedtuple

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit
from numba import types as nb_types
from numba.core import cgutils
from numba.extending import intrinsic

# (The automatic threshold's and the degeneracy test's constants reach the kernels through the
# options vector, read at run time; the Gaussian quantiles and the truncation table are fixed
# numbers, frozen into the compiled code.)
from deburr_lab.fit.threshold import (
    ABS_NORMAL_Q10,
    ABS_NORMAL_Q25,
    ABS_NORMAL_Q50,
    BAND_FACTOR,
    FIRST_ROUND_TRIALS,
    MAX_THRESHOLD_ROUNDS,
    NOISE_SUBSAMPLE,
    THRESHOLD_CAP,
    THRESHOLD_FLOOR,
    THRESHOLD_SETTLE,
    THRESHOLD_SIGMAS,
    TRUNC_C_ASC,
    TRUNC_RHO_ASC,
)
from deburr_lab.models.conic import DEGENERATE_RADIUS_FACTOR, DEGENERATE_SIDE

FAMILY_LINE = 0
FAMILY_POLY = 1
FAMILY_CIRCLE = 2

# Status codes returned by ``run``.
OK = 0
NOT_FINITE = 1

# Pre-test of a hypothesis on an evenly spaced subsample of this many points (profiles of at
# least four times as many points), rejecting at PRETEST_SIGMAS (Hoeffding bound exp(-2 * 2.5**2)
# = 4e-6 of rejecting one that is not worse than the best).
PRETEST_POINTS = 256
PRETEST_SIGMAS = 2.5
# Layout of the inliers' least-squares sums that _score_mask fills and _refit uses: line
# (n, sx, sz, sxx, szz, sxz); circle the Gauss-Newton normal equations (0-8), count (9) and
# the model they linearise (10-12); polynomial (_poly_sums) the power sums S[0..2d], then sum
# z u**j from POLY_RHS, the count at POLY_COUNT.
POLY_RHS = 13
POLY_COUNT = 20
S_SIZE = 21
# Largest polynomial degree with an in-kernel minimal solver (sizes the scratch arrays).
MAX_DEGREE = 6
# Degenerate minimal samples: points closer than this (mm), poly sample x closer than this in
# scaled u (1e-9 of the half-width), circle samples whose angle has |sin| below COLLINEAR_SIN
# (radius > ~1e6 x the sample's extent: indistinguishable from a line).
COINCIDENT = 1e-9
COINCIDENT_U = 1e-9
COLLINEAR_SIN = 1e-6
# The final local optimisation (and the one from a previous section's model) starts with a
# refit on the points within WIDE thresholds.
WIDE = 3.0
# A previous model whose refined inliers are fewer than this fraction of the points does not
# describe the section: the loop then samples globally (a cold start with an incumbent).
MIN_POOL_RATIO = 0.3
# No local optimisation inside the loop (LO-RANSAC): with the pre-test a hypothesis costs
# ~0.1-0.7 us, and an in-loop refit of each new best (~2 us, run while t_max - iterations > 100)
# made the benchmark's fits 4-15 % slower at the same accuracy, also with 40-50 % outliers and
# clutter; the final polish refits the winner.

# Tracking prefetches the next section (51 kB for 3,200 points) while it works on this one, in
# bursts of this many 64-byte lines between passes (bursts of 200 lines were dropped by the memory
# system; with ~11 bursts most of the section is in L2 before its first pass: -0.8 us a section).
PREFETCH_LINES = 72

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

#: One fit's working points and what every pass over them needs (built in :func:`_run`):
#: family, degree, ``inv_s`` (1 / the polynomial's x scale), the float64 and float32 working
#: coordinates, the squared threshold, MSAC or RANSAC scoring, local-optimisation rounds, and
#: whether to refine at all.
Frame = namedtuple("Frame", "family deg inv_s U Z U32 Z32 t2 msac steps refine")
#: Scratch of the least-squares refits: candidate parameters, their mask, the normal-equation
#: matrix and right-hand side, and their least-squares sums.
LS = namedtuple("LS", "lo lo_mask A rhs Sl")
#: The next section to prefetch (flat, empty for none) and how far it is requested.
Pre = namedtuple("Pre", "nxt pf")

# Scoring passes: sums may be reassociated (so the compiler vectorises them, 4-8 points per
# instruction); still deterministic for a given machine and cache, but not the sequential order.
_JIT_SUM = dict(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract"}, error_model="numpy")
# The float32 hot loop may also use reciprocal approximations of its divisions.
_JIT_VEC = dict(cache=True, nogil=True, fastmath={"reassoc", "nsz", "contract", "arcp"},
                error_model="numpy")

@intrinsic
def _prefetch(typingctx, arr, idx):
    """Software prefetch (into L2: llvm.prefetch, read, locality 2) of the cache line holding
    ``arr[idx]`` of a 1-D float64 array."""
    sig = nb_types.void(arr, idx)

    def codegen(context, builder, signature, args):
        ary = context.make_array(signature.args[0])(context, builder, args[0])
        i8p = llvm_ir.IntType(8).as_pointer()
        offset = builder.mul(args[1], llvm_ir.Constant(llvm_ir.IntType(64), 8))
        ptr = builder.gep(builder.bitcast(ary.data, i8p), [offset])
        i32 = llvm_ir.IntType(32)
        fn = cgutils.get_or_insert_function(
            builder.module, llvm_ir.FunctionType(llvm_ir.VoidType(), [i8p, i32, i32, i32]),
            "llvm.prefetch.p0")
        builder.call(fn, [ptr, i32(0), i32(2), i32(1)])
        return context.get_dummy_value()

    return sig, codegen


@njit(**_JIT)
def _pf(pre):
    """Prefetch the next PREFETCH_LINES cache lines of ``pre.nxt`` (the next section of a
    sweep, as a flat float64 array) from element ``pre.pf[0]`` on; nothing once it is all
    requested or for an empty ``nxt`` (a single fit)."""
    nxt = pre.nxt
    pf = pre.pf
    end = min(nxt.shape[0], pf[0] + 8 * PREFETCH_LINES)
    for i in range(pf[0], end, 8):
        _prefetch(nxt, i)
    pf[0] = end


@njit(**_JIT)
def _solve_inplace(A, b, n):
    """Gaussian elimination with partial pivoting on the leading n x n block; False if singular."""
    for k in range(n):
        p = k
        best = abs(A[k, k])
        for i in range(k + 1, n):
            if abs(A[i, k]) > best:
                best = abs(A[i, k])
                p = i
        if best < 1e-12:
            return False
        if p != k:
            for j in range(n):
                t = A[k, j]
                A[k, j] = A[p, j]
                A[p, j] = t
            t = b[k]
            b[k] = b[p]
            b[p] = t
        for i in range(k + 1, n):
            f = A[i, k] / A[k, k]
            if f != 0.0:
                for j in range(k, n):
                    A[i, j] -= f * A[k, j]
                b[i] -= f * b[k]
    for k in range(n - 1, -1, -1):
        s = b[k]
        for j in range(k + 1, n):
            s -= A[k, j] * b[j]
        b[k] = s / A[k, k]
    return True

@njit(**_JIT_VEC)
def _cost32(family, prm, deg, inv_s, U, Z, t2, msac):
    """Truncated cost of a hypothesis over the float32 working points: the hot loop.

    Returns (cost, inliers). MSAC: sum of min(d**2, t**2); RANSAC: the number of outliers. One
    branch-free pass, no inlier mask (the mask is written for the winner, :func:`_score_mask`).
    Polynomials are evaluated as sextics with zero-padded coefficients (a fixed Horner chain the
    compiler vectorises; a loop over the degree inside the point loop would not be).
    """
    n = U.shape[0]
    t2f = np.float32(t2)
    out = t2f if msac else np.float32(1.0)
    inw = np.float32(1.0) if msac else np.float32(0.0)
    s = np.float32(0.0)
    m = 0
    if family == FAMILY_LINE:
        a = np.float32(prm[0])
        b = np.float32(prm[1])
        c = np.float32(prm[2])
        for k in range(n):
            d = a * U[k] + b * Z[k] - c
            e = d * d
            s += e * inw if e < t2f else out
            m += 1 if e < t2f else 0
    elif family == FAMILY_CIRCLE:
        xc = np.float32(prm[0])
        zc = np.float32(prm[1])
        r = np.float32(prm[2])
        for k in range(n):
            dx = U[k] - xc
            dz = Z[k] - zc
            d = np.sqrt(dx * dx + dz * dz) - r
            e = d * d
            s += e * inw if e < t2f else out
            m += 1 if e < t2f else 0
    else:
        c0, c1, c2, c3, c4, c5, c6 = _sextic(prm, deg)
        si = inv_s
        f0 = np.float32(c0)
        f1 = np.float32(c1)
        f2 = np.float32(c2)
        f3 = np.float32(c3)
        f4 = np.float32(c4)
        f5 = np.float32(c5)
        f6 = np.float32(c6)
        g1 = np.float32(c1 * si)
        g2 = np.float32(2.0 * c2 * si)
        g3 = np.float32(3.0 * c3 * si)
        g4 = np.float32(4.0 * c4 * si)
        g5 = np.float32(5.0 * c5 * si)
        g6 = np.float32(6.0 * c6 * si)
        one = np.float32(1.0)
        for k in range(n):
            u = U[k]
            p = (((((f6 * u + f5) * u + f4) * u + f3) * u + f2) * u + f1) * u + f0
            q = ((((g6 * u + g5) * u + g4) * u + g3) * u + g2) * u + g1
            v = Z[k] - p
            e = v * v / (one + q * q)
            s += e * inw if e < t2f else out
            m += 1 if e < t2f else 0
    return float(s), m


@njit(**_JIT)
def _sextic(prm, deg):
    """Coefficients c0..c6 of a polynomial of degree <= 6, zero-padded."""
    return (prm[0], prm[1] if deg >= 1 else 0.0, prm[2] if deg >= 2 else 0.0,
            prm[3] if deg >= 3 else 0.0, prm[4] if deg >= 4 else 0.0,
            prm[5] if deg >= 5 else 0.0, prm[6] if deg >= 6 else 0.0)


@njit(**_JIT)
def _finite_params(prm, k):
    for j in range(k):
        if not math.isfinite(prm[j]):
            return False
    return True


@njit(**_JIT)
def _from_sample(fr, idx, ns, out, A, rhs):
    """Minimal-sample model of the points ``idx[:ns]`` of frame ``fr`` into ``out``; False for a
    degenerate sample (coincident points, repeated x, a nearly straight circle triple)."""
    family = fr.family
    deg = fr.deg
    U = fr.U
    Z = fr.Z
    if family == FAMILY_LINE:
        x0 = U[idx[0]]
        z0 = Z[idx[0]]
        dx = U[idx[1]] - x0
        dz = Z[idx[1]] - z0
        L = math.sqrt(dx * dx + dz * dz)
        if L < COINCIDENT:
            return False
        a = -dz / L
        b = dx / L
        out[0] = a
        out[1] = b
        out[2] = a * x0 + b * z0
        return True
    if family == FAMILY_CIRCLE:
        ax = U[idx[0]]
        az = Z[idx[0]]
        bx = U[idx[1]]
        bz = Z[idx[1]]
        cx = U[idx[2]]
        cz = Z[idx[2]]
        D = 2.0 * (ax * (bz - cz) + bx * (cz - az) + cx * (az - bz))
        # D / 2 = |ab| |ac| sin(angle at a): a nearly straight triple is degenerate.
        lab = math.sqrt((bx - ax) ** 2 + (bz - az) ** 2)
        lac = math.sqrt((cx - ax) ** 2 + (cz - az) ** 2)
        if lab < COINCIDENT or lac < COINCIDENT or abs(D) < 2.0 * COLLINEAR_SIN * lab * lac:
            return False
        a2 = ax * ax + az * az
        b2 = bx * bx + bz * bz
        c2 = cx * cx + cz * cz
        xc = (a2 * (bz - cz) + b2 * (cz - az) + c2 * (az - bz)) / D
        zc = (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / D
        out[0] = xc
        out[1] = zc
        out[2] = math.sqrt((ax - xc) ** 2 + (az - zc) ** 2)
        return True
    m = deg + 1
    for i in range(m):
        u = U[idx[i]]
        for j in range(i):
            if abs(u - U[idx[j]]) < COINCIDENT_U:
                return False
        v = 1.0
        for j in range(m):
            A[i, j] = v
            v *= u
        rhs[i] = Z[idx[i]]
    if not _solve_inplace(A, rhs, m):
        return False
    for j in range(m):
        out[j] = rhs[j]
    return True


@njit(**_JIT)
def _store_power_sums(S, s, r):
    """Power sums ``s[j] = sum u**j`` (13) and ``r[j] = sum z u**j`` (7) into their places in
    ``S`` (the layout :func:`_poly_sums` documents), the count ``s[0]`` included."""
    for j in range(13):
        S[j] = s[j]
    for j in range(7):
        S[POLY_RHS + j] = r[j]
    S[POLY_COUNT] = s[0]


@njit(**_JIT)
def _store_gauss_newton(S, prm, sums):
    """A circle's Gauss-Newton normal equations ``sums`` = (upper triangle a00, a01, a02, a11,
    a12, right-hand side g0, g1, g2, inlier count) and the model ``prm`` they were taken around
    into ``S`` (what :func:`_refit` reads)."""
    a00, a01, a02, a11, a12, g0, g1, g2, cnt = sums
    S[0] = a00
    S[1] = a01
    S[2] = a02
    S[3] = a11
    S[4] = a12
    S[5] = cnt
    S[6] = g0
    S[7] = g1
    S[8] = g2
    S[9] = cnt
    S[10] = prm[0]
    S[11] = prm[1]
    S[12] = prm[2]


@njit(**_JIT_SUM)
def _poly_sums(U, Z, mask, deg, S):
    """Power sums ``S[j] = sum u**j`` (j <= 2 deg), ``S[POLY_RHS + j] = sum z u**j`` (j <= deg)
    and the count ``S[POLY_COUNT]`` over the points of ``mask``.

    Scalar accumulators and no branch (a point outside the mask enters with weight 0); one loop
    per degree class so that none has a branch inside and each vectorises.
    """
    n = U.shape[0]
    s0 = s1 = s2 = s3 = s4 = s5 = s6 = s7 = s8 = s9 = s10 = s11 = s12 = 0.0
    r0 = r1 = r2 = r3 = r4 = r5 = r6 = 0.0
    if deg <= 2:
        for k in range(n):
            u = U[k]
            zk = Z[k]
            w0 = 1.0 if mask[k] else 0.0
            w1 = w0 * u
            w2 = w1 * u
            w3 = w2 * u
            w4 = w3 * u
            s0 += w0
            s1 += w1
            s2 += w2
            s3 += w3
            s4 += w4
            r0 += w0 * zk
            r1 += w1 * zk
            r2 += w2 * zk
    elif deg <= 4:
        for k in range(n):
            u = U[k]
            zk = Z[k]
            w0 = 1.0 if mask[k] else 0.0
            w1 = w0 * u
            w2 = w1 * u
            w3 = w2 * u
            w4 = w3 * u
            w5 = w4 * u
            w6 = w5 * u
            w7 = w6 * u
            w8 = w7 * u
            s0 += w0
            s1 += w1
            s2 += w2
            s3 += w3
            s4 += w4
            s5 += w5
            s6 += w6
            s7 += w7
            s8 += w8
            r0 += w0 * zk
            r1 += w1 * zk
            r2 += w2 * zk
            r3 += w3 * zk
            r4 += w4 * zk
    else:
        for k in range(n):
            u = U[k]
            zk = Z[k]
            w0 = 1.0 if mask[k] else 0.0
            w1 = w0 * u
            w2 = w1 * u
            w3 = w2 * u
            w4 = w3 * u
            w5 = w4 * u
            w6 = w5 * u
            w7 = w6 * u
            w8 = w7 * u
            w9 = w8 * u
            w10 = w9 * u
            w11 = w10 * u
            w12 = w11 * u
            s0 += w0
            s1 += w1
            s2 += w2
            s3 += w3
            s4 += w4
            s5 += w5
            s6 += w6
            s7 += w7
            s8 += w8
            s9 += w9
            s10 += w10
            s11 += w11
            s12 += w12
            r0 += w0 * zk
            r1 += w1 * zk
            r2 += w2 * zk
            r3 += w3 * zk
            r4 += w4 * zk
            r5 += w5 * zk
            r6 += w6 * zk
    _store_power_sums(S, (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12),
                      (r0, r1, r2, r3, r4, r5, r6))


@njit(**_JIT)
def _poly_solve(S, deg, out, A, rhs):
    """The polynomial's normal equations from its power sums ``S`` (:func:`_poly_sums`) solved
    into ``out``; False with fewer points than coefficients or a singular system."""
    m = deg + 1
    if S[POLY_COUNT] < m:
        return False
    for i in range(m):
        rhs[i] = S[POLY_RHS + i]
        for j in range(m):
            A[i, j] = S[i + j]
    if not _solve_inplace(A, rhs, m):
        return False
    for j in range(m):
        out[j] = rhs[j]
    return True


@njit(**_JIT)
def _poly_sums_update(U, Z, old, new, deg, S):
    """Turn the power sums ``S`` of mask ``old`` into those of mask ``new``.

    Successive masks of a local optimisation differ in a few points (40 of 3,200 on average
    between a tracked section's wide band and its first refit's inliers in the benchmark sweep):
    the masks are compared eight bytes at a time and only the points that left (subtracted) or
    joined (added) are summed, ~0.3 us + 8 ns per moved point instead of the sums' ~2 us pass.
    The same products are added and subtracted, so the sums agree with a fresh pass to ~1e-16
    of their size. Past n / 16 moved points the fresh pass is cheaper and runs instead.
    """
    n = U.shape[0]
    nw = n // 8
    wo = old[: 8 * nw].view(np.uint64)
    wn = new[: 8 * nw].view(np.uint64)
    limit = n // 16
    moved = 0
    s0, s1, s2, s3, s4, s5, s6 = S[0], S[1], S[2], S[3], S[4], S[5], S[6]
    s7, s8, s9, s10, s11, s12 = S[7], S[8], S[9], S[10], S[11], S[12]
    r0, r1, r2, r3 = S[POLY_RHS], S[POLY_RHS + 1], S[POLY_RHS + 2], S[POLY_RHS + 3]
    r4, r5, r6 = S[POLY_RHS + 4], S[POLY_RHS + 5], S[POLY_RHS + 6]
    for i in range(nw + 1):
        if i < nw:
            if wo[i] == wn[i]:
                continue
            lo = 8 * i
            hi = lo + 8
        else:
            lo = 8 * nw
            hi = n
        for k in range(lo, hi):
            if old[k] == new[k]:
                continue
            moved += 1
            w0 = 1.0 if new[k] else -1.0
            u = U[k]
            zk = Z[k]
            w1 = w0 * u
            w2 = w1 * u
            w3 = w2 * u
            w4 = w3 * u
            s0 += w0
            s1 += w1
            s2 += w2
            s3 += w3
            s4 += w4
            r0 += w0 * zk
            r1 += w1 * zk
            r2 += w2 * zk
            if deg > 2:
                w5 = w4 * u
                w6 = w5 * u
                w7 = w6 * u
                w8 = w7 * u
                s5 += w5
                s6 += w6
                s7 += w7
                s8 += w8
                r3 += w3 * zk
                r4 += w4 * zk
                if deg > 4:
                    w9 = w8 * u
                    w10 = w9 * u
                    w11 = w10 * u
                    w12 = w11 * u
                    s9 += w9
                    s10 += w10
                    s11 += w11
                    s12 += w12
                    r5 += w5 * zk
                    r6 += w6 * zk
        if moved > limit:
            _poly_sums(U, Z, new, deg, S)
            return
    _store_power_sums(S, (s0, s1, s2, s3, s4, s5, s6, s7, s8, s9, s10, s11, s12),
                      (r0, r1, r2, r3, r4, r5, r6))


@njit(**_JIT_SUM)
def _refit(fr, mask, out, A, rhs, S):
    """Least-squares model on the points of ``mask`` into ``out``; False if it cannot be fitted.

    line: total least squares; polynomial: vertical least squares (normal equations from power
    sums, u in [-1, 1]); circle: a Gauss-Newton step on the geometric distances (the local
    optimisation's rounds iterate it). ``S`` holds the sums of ``mask`` (filled by
    :func:`_score_mask` with it).
    """
    family = fr.family
    deg = fr.deg
    U = fr.U
    Z = fr.Z
    if family == FAMILY_LINE:
        # Total least squares from the inliers' moments (S, filled by _score_mask).
        cnt = S[0]
        if cnt < 2:
            return False
        mx = S[1] / cnt
        mz = S[2] / cnt
        cxx = S[3] / cnt - mx * mx
        czz = S[4] / cnt - mz * mz
        cxz = S[5] / cnt - mx * mz
        theta = 0.5 * math.atan2(2.0 * cxz, cxx - czz)
        a = -math.sin(theta)
        b = math.cos(theta)
        out[0] = a
        out[1] = b
        out[2] = a * mx + b * mz
        return True
    if family == FAMILY_POLY:
        # Normal equations from the inliers' power sums.
        _poly_sums(U, Z, mask, deg, S)
        return _poly_solve(S, deg, out, A, rhs)
    # One Gauss-Newton step on the geometric distances |p - c| - r of the inliers, from the
    # normal equations _score_mask accumulated around the model it scored (S[10:13]).
    if S[9] < 3:
        return False
    A[0, 0] = S[0]
    A[0, 1] = S[1]
    A[0, 2] = S[2]
    A[1, 0] = S[1]
    A[1, 1] = S[3]
    A[1, 2] = S[4]
    A[2, 0] = S[2]
    A[2, 1] = S[4]
    A[2, 2] = S[5]
    rhs[0] = S[6]
    rhs[1] = S[7]
    rhs[2] = S[8]
    if not _solve_inplace(A, rhs, 3):
        return False
    xc = S[10] + rhs[0]
    zc = S[11] + rhs[1]
    r = S[12] + rhs[2]
    if not (r > 0.0 and math.isfinite(xc) and math.isfinite(zc) and math.isfinite(r)):
        return False
    out[0] = xc
    out[1] = zc
    out[2] = abs(r)
    return True


@njit(**_JIT_SUM)
def _score_mask(fr, prm, t2, mask, S):
    """Full cost of a hypothesis, its inlier count, and its inlier mask written into ``mask``.

    float64, branch-free loops (one per family). ``S`` (S_SIZE,) receives the inliers'
    least-squares sums (line moments, a circle's Gauss-Newton normal equations around ``prm``):
    the refit of the local optimisation then needs no pass of its own.
    """
    family = fr.family
    deg = fr.deg
    inv_s = fr.inv_s
    U = fr.U
    Z = fr.Z
    msac = fr.msac
    n = U.shape[0]
    cost = 0.0
    cnt = 0
    out_cost = t2 if msac else 1.0
    in_cost = 1.0 if msac else 0.0
    if family == FAMILY_LINE:
        a = prm[0]
        b = prm[1]
        c = prm[2]
        sx = 0.0
        sz = 0.0
        sxx = 0.0
        szz = 0.0
        sxz = 0.0
        # Adding w * x with w = 0 leaves a sum unchanged: the sums of the branching loop.
        for k in range(n):
            x = U[k]
            z = Z[k]
            d = a * x + b * z - c
            e = d * d
            inl = e < t2
            mask[k] = inl
            w = 1.0 if inl else 0.0
            cnt += 1 if inl else 0
            cost += e * in_cost if inl else out_cost
            sx += w * x
            sz += w * z
            sxx += w * (x * x)
            szz += w * (z * z)
            sxz += w * (x * z)
        S[0] = cnt
        S[1] = sx
        S[2] = sz
        S[3] = sxx
        S[4] = szz
        S[5] = sxz
    elif family == FAMILY_CIRCLE:
        xc = prm[0]
        zc = prm[1]
        r = prm[2]
        a00 = a01 = a02 = a11 = a12 = g0 = g1 = g2 = 0.0
        for k in range(n):
            dx = U[k] - xc
            dz = Z[k] - zc
            rho = math.sqrt(dx * dx + dz * dz)
            d = rho - r
            d2 = d * d
            inl = d2 < t2
            mask[k] = inl
            cnt += 1 if inl else 0
            cost += d2 * in_cost if inl else out_cost
            # Gauss-Newton normal equations of the inliers (weight 0 for an outlier), Jacobian
            # of d = |p - c| - r: (-dx / rho, -dz / rho, -1).
            wt = (1.0 if inl else 0.0) / (rho if rho > 0.0 else 1.0)
            j0 = -dx * wt
            j1 = -dz * wt
            res = d if inl else 0.0
            a00 += j0 * j0
            a01 += j0 * j1
            a02 -= j0
            a11 += j1 * j1
            a12 -= j1
            g0 -= j0 * res
            g1 -= j1 * res
            g2 += res
        _store_gauss_newton(S, prm, (a00, a01, a02, a11, a12, g0, g1, g2, cnt))
    else:
        c0, c1, c2, c3, c4, c5, c6 = _sextic(prm, deg)
        g1 = c1 * inv_s
        g2 = 2.0 * c2 * inv_s
        g3 = 3.0 * c3 * inv_s
        g4 = 4.0 * c4 * inv_s
        g5 = 5.0 * c5 * inv_s
        g6 = 6.0 * c6 * inv_s
        for k in range(n):
            u = U[k]
            p = (((((c6 * u + c5) * u + c4) * u + c3) * u + c2) * u + c1) * u + c0
            q = ((((g6 * u + g5) * u + g4) * u + g3) * u + g2) * u + g1
            v = Z[k] - p
            e = v * v / (1.0 + q * q)
            inl = e < t2
            mask[k] = inl
            cnt += 1 if inl else 0
            cost += e * in_cost if inl else out_cost
        # (the power sums for a refit: _poly_sums, only when a refit runs)
    return cost, cnt


@njit(**_JIT_VEC)
def _score_rough(fr, prm, t2, mask, S, tc):
    """:func:`_score_mask` over the float32 working points, in float32 (circle, polynomial):
    the first step of a local optimisation from a rough model (a minimal sample's, a previous
    section's), whose refit is then scored in float64. A quarter of the float64 pass's time
    (16 points per instruction, float32 square roots). Returns (cost, inliers, cost at the
    threshold ``tc``); the circle's Gauss-Newton sums go into ``S`` as in _score_mask (float32
    sums: ~1e-6 relative, a step of the local optimisation only).
    """
    family = fr.family
    deg = fr.deg
    inv_s = fr.inv_s
    U32 = fr.U32
    Z32 = fr.Z32
    msac = fr.msac
    n = U32.shape[0]
    t2f = np.float32(t2)
    tcf = np.float32(tc)
    out = t2f if msac else np.float32(1.0)
    outc = tcf if msac else np.float32(1.0)
    inw = np.float32(1.0) if msac else np.float32(0.0)
    zero = np.float32(0.0)
    one = np.float32(1.0)
    cost = zero
    ccost = zero
    cnt = 0
    if family == FAMILY_CIRCLE:
        xc = np.float32(prm[0])
        zc = np.float32(prm[1])
        r = np.float32(prm[2])
        a00 = a01 = a02 = a11 = a12 = g0 = g1 = g2 = zero
        for k in range(n):
            dx = U32[k] - xc
            dz = Z32[k] - zc
            rho = np.sqrt(dx * dx + dz * dz)
            d = rho - r
            d2 = d * d
            inl = d2 < t2f
            mask[k] = inl
            cnt += 1 if inl else 0
            cost += d2 * inw if inl else out
            ccost += d2 * inw if d2 < tcf else outc
            wt = (one if inl else zero) / (rho if rho > zero else one)
            j0 = -dx * wt
            j1 = -dz * wt
            res = d if inl else zero
            a00 += j0 * j0
            a01 += j0 * j1
            a02 -= j0
            a11 += j1 * j1
            a12 -= j1
            g0 -= j0 * res
            g1 -= j1 * res
            g2 += res
        _store_gauss_newton(S, prm, (a00, a01, a02, a11, a12, g0, g1, g2, cnt))
    else:
        c0, c1, c2, c3, c4, c5, c6 = _sextic(prm, deg)
        f0 = np.float32(c0)
        f1 = np.float32(c1)
        f2 = np.float32(c2)
        f3 = np.float32(c3)
        f4 = np.float32(c4)
        f5 = np.float32(c5)
        f6 = np.float32(c6)
        g1 = np.float32(c1 * inv_s)
        g2 = np.float32(2.0 * c2 * inv_s)
        g3 = np.float32(3.0 * c3 * inv_s)
        g4 = np.float32(4.0 * c4 * inv_s)
        g5 = np.float32(5.0 * c5 * inv_s)
        g6 = np.float32(6.0 * c6 * inv_s)
        for k in range(n):
            u = U32[k]
            p = (((((f6 * u + f5) * u + f4) * u + f3) * u + f2) * u + f1) * u + f0
            q = ((((g6 * u + g5) * u + g4) * u + g3) * u + g2) * u + g1
            v = Z32[k] - p
            e = v * v / (one + q * q)
            inl = e < t2f
            mask[k] = inl
            cnt += 1 if inl else 0
            cost += e * inw if inl else out
            ccost += e * inw if e < tcf else outc
    return float(cost), cnt, float(ccost)


@njit(**_JIT)
def _score_step(rough, fr, prm, mask, S):
    """(cost, inliers) and the mask of ``prm`` at the threshold: :func:`_score_rough` over the
    float32 points when ``rough``, else :func:`_score_mask`."""
    if rough:
        c, m, _ = _score_rough(fr, prm, fr.t2, mask, S, fr.t2)
        return c, m
    return _score_mask(fr, prm, fr.t2, mask, S)


@njit(**_JIT)
def _polish_start(fr, best, mask, wide, Sb, ls, pre, keep):
    """First step of a local optimisation from a rough model ``best``: a mask pass on the points
    within ``wide`` thresholds (when ``wide`` > 1; float32 for circle and polynomial, float64 for a
    line, whose moments would cancel in float32), the refit on it, and the float64 mask pass of
    whichever of the two models costs less at the threshold (the refit's, nearly always).
    ``best``, ``mask`` and the sums ``Sb`` are updated (with ``keep``, a polynomial's power sums of
    ``mask`` for :func:`_local_opt`, and, but for a line, that mask pass in float32:
    ``_local_opt`` then needs ``rough``); returns (cost, inliers, refits)."""
    family = fr.family
    t2 = fr.t2
    lo, lo_mask, A, rhs, Sl = ls
    k = best.shape[0]
    band = t2 * wide * wide if wide > 1.0 else t2
    if family == FAMILY_LINE:
        _score_mask(fr, best, band, lo_mask, Sl)
        c_r = _cost32(family, best, fr.deg, fr.inv_s, fr.U32, fr.Z32, t2, fr.msac)[0]
    else:
        c_r = _score_rough(fr, best, band, lo_mask, Sl, t2)[2]
    _pf(pre)
    # Followed by a local optimisation, a polynomial or circle scores this step in float32 too:
    # only its mask (and its sums) go on, into the next refit, whose float64 pass decides
    # (_local_opt). (A circle's Gauss-Newton sums in float32: ~1e-6 relative, ~2 nm in x and z
    # for the rounded centre, against microns of noise.)
    rough = keep and family != FAMILY_LINE
    if _refit(fr, lo_mask, lo, A, rhs, Sl) and _finite_params(lo, k):
        _pf(pre)
        c, m = _score_step(rough, fr, lo, mask, Sb)
        _pf(pre)
        r = 1
        if c <= c_r:
            for j in range(k):
                best[j] = lo[j]
        else:
            c, m = _score_step(rough, fr, best, mask, Sb)
    else:
        c, m = _score_step(rough, fr, best, mask, Sb)
        r = 0
    if keep and family == FAMILY_POLY:
        # The power sums of ``mask`` from those of the band (the refit's pass computed them,
        # also when the solve failed after it)
        _copy(Sb, Sl)
        _poly_sums_update(fr.U, fr.Z, lo_mask, mask, fr.deg, Sb)
    return c, m, r


@njit(**_JIT)
def _key(b):
    """The order-preserving key of float64 bits ``b`` (see :func:`_masked_key_range`)."""
    return b ^ ((b >> 63) & np.int64(0x7FFFFFFFFFFFFFFF))


@njit(**_JIT)
def _masked_key_range(B, mask):
    """(min, max) over ``mask`` of the order-preserving integer keys of the float64 values whose
    bits are ``B`` (``U.view(int64)``; key = bits with all but the sign bit flipped for a negative
    value, its own inverse): an integer min/max reduction, which the compiler vectorises (a float
    one it does not: 1.7 -> 0.5 us for 3,200 points). (MAX, -MAX) for an empty mask."""
    big = np.int64(0x7FFFFFFFFFFFFFFF)
    lo = big
    hi = -big
    for i in range(B.shape[0]):
        key = _key(B[i])
        inl = mask[i]
        lo = min(lo, key if inl else big)
        hi = max(hi, key if inl else -big)
    return lo, hi


@njit(**_JIT)
def _copy(dst, src):
    """``dst[:] = src`` for 1-D arrays of one length (numba's slice assignment goes through
    generic indexing: 1.3 us for a 3,200-point mask, this loop 0.03 us)."""
    for i in range(src.shape[0]):
        dst[i] = src[i]


@njit(**_JIT)
def _fill(dst, value):
    for i in range(dst.shape[0]):
        dst[i] = value


@njit(**_JIT)
def _t_max(log1mp, ratio, ns, cap):
    """ceil(log(1-P) / log(1-r**n)), clipped to [1, cap]; log1mp = log(1-P) (-inf for P = 1)."""
    if ratio >= 1.0:
        return 1
    if ratio <= 0.0:
        return cap
    pn = ratio ** ns
    den = math.log1p(-pn)
    if den == 0.0:
        return cap
    t = log1mp / den
    if not t < cap:  # also catches inf and nan
        return cap
    return max(1, int(math.ceil(t)))


@njit(**_JIT)
def _seed(rs, seed):
    """State of the sampler's generator (splitmix64) from a 32-bit seed."""
    rs[0] = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(0x632BE59BD9B4E019)


@njit(**_JIT)
def _randint(rs, n):
    """Uniform integer in [0, n) (n < 2**32): splitmix64 (Steele, Lea & Flood 2014), the top 32
    bits scaled by n (Lemire's multiply-shift; bias below 2**-32 * n)."""
    x = rs[0] + np.uint64(0x9E3779B97F4A7C15)
    rs[0] = x
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    x = x ^ (x >> np.uint64(31))
    return np.int64(((x >> np.uint64(32)) * np.uint64(n)) >> np.uint64(32))


@njit(**_JIT)
def _frame(P, cx, cz, inv_s, U, Z, U32, Z32):
    """One pass over the (N, 2) input into the working arrays (float64 and float32 copies);
    returns the number of descents in x (0: the profile is in x order), or -1 when a coordinate
    is not finite (x - x is 0 for a finite x and NaN otherwise; an integer count, so that the
    loop vectorises without reassociating float sums, under which the test could be folded away).

    The input is read as a flat array: the compiler vectorises the de-interleave of ``F[2 i]``,
    ``F[2 i + 1]`` but not of ``P[i, 0]``, ``P[i, 1]`` (half the time for 3,200 points), and the
    four output streams then fit in one loop.
    """
    n = P.shape[0]
    F = np.ascontiguousarray(P).reshape(-1)
    bad = 0
    unsorted = 0
    prev = -math.inf
    for i in range(n):
        u = (F[2 * i] - cx) * inv_s
        w = F[2 * i + 1] - cz
        U[i] = u
        Z[i] = w
        bad += 0 if ((u - u) + (w - w)) == 0.0 else 1
        unsorted += 1 if u < prev else 0
        prev = u
        U32[i] = u
        Z32[i] = w
    if bad:
        return -1
    return unsorted


@njit(**_JIT)
def _draw(rs, n_pool, pool, ns, idx, spread, order):
    """Draw ns distinct point indices; ``spread`` keeps them apart along x (rank gap >= pool/(3 ns)).

    Indices are drawn in [0, n_pool) and mapped through ``pool`` (a previous model's inliers) or
    ``order`` (the x order of an unsorted profile) when given.
    """
    min_gap = n_pool // (3 * ns) if spread else 0
    ok = False
    for attempt in range(64):
        ok = True
        for i in range(ns):
            j = _randint(rs, n_pool)
            for k in range(i):
                if idx[k] == j or (min_gap > 0 and abs(idx[k] - j) < min_gap):
                    ok = False
                    break
            if not ok:
                break
            idx[i] = j
        if ok:
            break
    if not ok:
        # Crowded pool: fall back to distinct indices without the gap rule.
        i = 0
        while i < ns:
            j = _randint(rs, n_pool)
            dup = False
            for k in range(i):
                if idx[k] == j:
                    dup = True
            if not dup:
                idx[i] = j
                i += 1
    if pool.shape[0] > 0:
        for i in range(ns):
            idx[i] = pool[idx[i]]
    elif order.shape[0] > 0:
        for i in range(ns):
            idx[i] = order[idx[i]]


@njit(**_JIT)
def _draw_inliers(rs, mask, cnt, ns, idx, spread):
    """Draw ns distinct indices among the True entries of ``mask`` (``cnt`` of them, at least 30 %
    of the points) by rejection; ``spread`` keeps them >= cnt / (3 ns) inliers apart in index."""
    n = mask.shape[0]
    min_gap = (cnt // (3 * ns)) * n // max(cnt, 1) if spread else 0
    for attempt in range(64):
        ok = True
        for i in range(ns):
            j = _randint(rs, n)
            while not mask[j]:
                j = _randint(rs, n)
            for kk in range(i):
                if idx[kk] == j or (min_gap > 0 and abs(idx[kk] - j) < min_gap):
                    ok = False
                    break
            if not ok:
                break
            idx[i] = j
        if ok:
            return
    i = 0
    while i < ns:
        j = _randint(rs, n)
        if not mask[j]:
            continue
        dup = False
        for kk in range(i):
            if idx[kk] == j:
                dup = True
        if not dup:
            idx[i] = j
            i += 1


@njit(**_JIT)
def _local_opt(fr, best, best_mask, start, Sb, ls, pre, rough):
    """Refit on the inliers while that lowers the cost; best/best_mask (and the sums Sb)
    updated in place. The loop stops when a refit does not lower the cost or the inlier count
    settles. A polynomial's refit solves from ``Sb``, which must hold the power sums of
    ``best_mask`` (:func:`_polish_start` with ``keep``); they are carried to the next mask by
    :func:`_poly_sums_update`. ``rough``: ``cost``, ``cnt`` and ``best_mask`` come from a float32
    pass (a polynomial's or circle's first step), redone in float64 if no refit improves on
    them. ``start`` = (cost, cnt) of ``best``; at most ``fr.steps`` refits."""
    family = fr.family
    deg = fr.deg
    lo, lo_mask, A, rhs, Sl = ls
    cost, cnt = start
    k = best.shape[0]
    refits = 0
    exact = not rough
    for _ in range(fr.steps):
        if not (_poly_solve(Sb, deg, lo, A, rhs) if family == FAMILY_POLY
                else _refit(fr, best_mask, lo, A, rhs, Sb)):
            break
        refits += 1
        _pf(pre)
        c, m = _score_mask(fr, lo, fr.t2, lo_mask, Sl)
        _pf(pre)
        if c < cost:
            cost = c
            exact = True
            # Another round only if the inlier set still moved noticeably (> 0.2 %).
            settled = abs(m - cnt) <= max(2, cnt // 500)
            cnt = m
            for j in range(k):
                best[j] = lo[j]
            if family != FAMILY_POLY:
                _copy(Sb, Sl)
            elif not settled:  # (the next round's power sums; none after the last round)
                _poly_sums_update(fr.U, fr.Z, best_mask, lo_mask, deg, Sb)
            _copy(best_mask, lo_mask)
            if settled:
                break
        else:
            break
    if not exact:
        cost, cnt = _score_mask(fr, best, fr.t2, best_mask, Sb)
    return cost, cnt, refits


#: The working arrays of one fit (:func:`_workspace`): float64 and float32 working coordinates,
#: a scratch mask, the pre-test subsample, parameter vectors (best, candidate, refit), the
#: least-squares sums of the best model and of a refit, the normal-equation matrix and
#: right-hand side, a sample's indices, the sampler's state, a spare mask (the automatic
#: threshold's refit), a buffer for the noise estimates and the band's histogram.
Work = namedtuple("Work",
                  "U Z U32 Z32 lo_mask Us Zs best cand lo Sb Sl A rhs idx rs spare buf hist")
#: What the hypothesis loop of one fit reads and does not change: sample size, parameter
#: count, spread samples, log(1 - P), the cap on hypotheses, the pre-test's margin, whether it
#: runs, whether samples come from a previous model's inliers, and a circle's bounds (largest
#: radius; the x - in the working frame - its extent must reach on either side).
Loop = namedtuple("Loop",
                  "ns k spread log1mp max_trials margin use_pretest pool_mask rmax ulo uhi")
#: The sampler and the minimal solver: the sampler's state, a sample's indices, the x order of
#: an unsorted profile (or empty), the pre-test subsample, the solver's matrix and right-hand
#: side.
Draw = namedtuple("Draw", "rs idx order Us Zs A rhs")

# Slots of the options vector ``opts`` of :func:`fit_one` and :func:`fit_sweep` (float64;
# integers and flags are stored exactly).
O_FAMILY = 0
O_DEG = 1
O_THRESHOLD = 2    # inlier distance, mm; NaN: automatic (see _fit_auto)
O_LOG1MP = 3       # log(1 - P)
O_MAX_TRIALS = 4
O_MSAC = 5
O_REFINE = 6
O_SPREAD = 7
O_LO_STEPS = 8
O_SEED = 9         # fit_one: the sampler's seed (fit_sweep: per section, ``seeds``)
O_ACCEPT = 10      # fit_sweep: a warm fit is kept at >= accept x the previous inlier ratio
O_MIN_INL = 11     # fewest inliers of a successful fit
O_HAS_INIT = 12    # fit_sweep: continue from the model at O_INIT, whose inlier ratio was ...
O_RATIO0 = 13      # ... this (0: any warm fit is accepted)
O_BAND = 14        # the automatic threshold (threshold.py): band factor, sigmas, cap, settle,
O_SIGMAS = 15      # floor, rounds and the subsample of second differences / residuals
O_CAP = 16
O_SETTLE = 17
O_FLOOR = 18
O_ROUNDS = 19
O_NOISE_SUB = 20
O_DEG_RADIUS = 21  # a degenerate circle (models.conic): radius factor, share beside on a side
O_DEG_SIDE = 22
O_FIRST_TRIALS = 23  # the automatic threshold's first round: at most this many hypotheses
O_INIT = 24        # up to MAX_DEGREE + 2 values: a model in absolute parameters
O_SIZE = O_INIT + MAX_DEGREE + 2

# Bins of the histogram the band's median is read from (_band_noise).
BAND_BINS = 256

# Columns of fit_sweep's per-section float outputs ``fstats``.
F_THRESHOLD = 0    # in: the section's threshold (NaN: automatic); out: the one used
F_COST = 1
F_NOISE = 2        # noise sigma from the residuals in a band around the model (_band_noise)
F_SIZE = 3
# Columns of fit_sweep's per-section integer outputs ``istats``.
I_STATUS = 0
I_ITERS = 1
I_TMAX = 2
I_NINL = 3
I_NDEGEN = 4
I_NREFITS = 5
I_COLD = 6
I_SIZE = 7

@njit(**_JIT)
def _workspace(n):
    """The working arrays of :func:`_run` for profiles of up to ``n`` points (:data:`Work`): a
    sweep allocates them once instead of 18 allocations per section (~0.3 us of a ~18 us
    tracked section); ``_run`` takes the leading part it needs and writes everything before it
    reads it."""
    m = MAX_DEGREE + 1
    return Work(np.empty(n), np.empty(n), np.empty(n, np.float32), np.empty(n, np.float32),
                np.empty(n, np.bool_), np.empty(PRETEST_POINTS, np.float32),
                np.empty(PRETEST_POINTS, np.float32), np.zeros(m), np.zeros(m), np.zeros(m),
                np.zeros(S_SIZE), np.zeros(S_SIZE), np.zeros((m, m)), np.zeros(m),
                np.zeros(m, np.int64), np.empty(1, np.uint64), np.empty(n, np.bool_),
                np.empty(n + 8), np.zeros(BAND_BINS, np.int64))


@njit(**_JIT)
def fit_one(opts, P, init, mask):
    """One profile's adaptive MSAC/RANSAC fit (:func:`_fit`, no next section to prefetch).

    ``opts``: the options vector (``O_*``; threshold NaN: automatic); ``init``: a model to
    start from in absolute parameters (empty: none); ``mask``: out, the inliers. Returns
    ``(status, params, iterations, t_max, cost, n_inliers, n_degenerate, n_refits, noise,
    threshold)`` (see :func:`_run`; the threshold the fit used)."""
    pre = Pre(np.empty(0), np.zeros(1, np.int64))
    return _fit(opts, opts[O_THRESHOLD], int(opts[O_SEED]), P, init, mask, pre,
                _workspace(P.shape[0]))


@njit(**_JIT)
def _fit(opts, thr, seed, P, init, mask, pre, ws):
    """:func:`_run` at threshold ``thr``, or with the automatic threshold (:func:`_fit_auto`)
    when that is NaN; :func:`_run`'s tuple and the threshold used."""
    if math.isnan(thr):
        return _fit_auto(opts, seed, P, init, mask, pre, ws)
    return _run(opts, thr, seed, P, init, mask, pre, ws) + (thr,)


@njit(**_JIT)
def _ok(res, min_inl):
    """A successful :func:`_run` result: finite cost and at least ``min_inl`` inliers."""
    return res[0] == OK and math.isfinite(res[4]) and res[5] >= min_inl


@njit(**_JIT)
def _fit_auto(opts, seed, P, init, mask, pre, ws):
    """The automatic threshold (``fit.consensus.auto_threshold_fit``, compiled): a first guess
    of 3 noise sigmas from second differences (:func:`_noise_d2`), a fit with at most
    ``opts[O_FIRST_TRIALS]`` hypotheses, then rounds of "3
    sigmas of the residuals within a band of a few thresholds around the model, corrected for
    the band's truncation (:func:`_band_noise`); refit from the model" until the threshold
    settles - never above a cap from the median-based noise of the second differences, never
    below the floor (``threshold.py``: BAND_FACTOR, THRESHOLD_CAP, THRESHOLD_SETTLE,
    THRESHOLD_FLOOR). A refit that
    fails leaves the previous fit. The rule's constants come from ``opts`` (O_BAND .. O_ROUNDS).
    Returns :func:`_run`'s tuple and the threshold."""
    sigmas = opts[O_SIGMAS]
    floor = opts[O_FLOOR]
    sq, smed = _noise_d2(P, ws.buf, int(opts[O_NOISE_SUB]))
    t = max(sigmas * sq, floor)
    cap = max(opts[O_CAP] * sigmas * smed, t)
    min_inl = int(opts[O_MIN_INL])
    # The first round only has to place the band: its hypotheses are capped (a first guess
    # below the noise leaves few inliers, and a 7-point sample's t_max reached the 10,000 cap,
    # 5-10 ms, on textured real rows); a round that moves the threshold then runs in full.
    first = opts.copy()
    first[O_MAX_TRIALS] = min(opts[O_MAX_TRIALS], opts[O_FIRST_TRIALS])
    res = _run(first, t, seed, P, init, mask, pre, ws)
    n = P.shape[0]
    for r in range(int(opts[O_ROUNDS])):
        if not _ok(res, min_inl):
            break
        noise = res[8]
        if not math.isfinite(noise):
            break
        t1 = max(min(sigmas * noise, cap), floor)
        if abs(t1 - t) <= opts[O_SETTLE] * t:
            break
        spare = ws.spare[:n]
        kv = _kernel_len(int(opts[O_FAMILY]), int(opts[O_DEG]))
        again = _run(opts, t1, _round_seed(seed, r + 1), P, res[1][:kv].copy(), spare, pre, ws)
        if not _ok(again, min_inl):
            break
        _copy(mask, spare)
        res = again
        t = t1
    return res + (t,)


@njit(**_JIT)
def _kernel_len(family, deg):
    """Entries of a model's kernel vector (the leading part of ``params`` that ``init`` reads)."""
    return deg + 2 if family == FAMILY_POLY else 3


@njit(**_JIT)
def _round_seed(seed, r):
    """The sampler's seed of the automatic threshold's refit ``r`` (32 bits, from ``seed``)."""
    x = (np.uint64(seed) + np.uint64(r) * np.uint64(0x9E3779B97F4A7C15))
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    return np.int64(x >> np.uint64(32))


@njit(**_JIT)
def _noise_d2(P, buf, sub):
    """``(sigma_q, sigma_median)``: the noise from |second differences| of z in x order on a
    strided subsample of at most ``sub`` of them (``threshold.noise_from_differences``): from
    their 10 % quantile (25 %, 50 % when it is 0, on quantised heights) and their median, over
    the matching quantiles of |N(0, 6 sigma**2)|. Quantiles by cascaded selection (median, then
    within the lower half)."""
    n = P.shape[0]
    if n < 5:
        return 0.0, 0.0
    unsorted = 0
    for i in range(1, n):
        unsorted += P[i, 0] < P[i - 1, 0]
    m_all = n - 2
    step = max(1, m_all // sub)
    m = (m_all + step - 1) // step
    d = buf[:m]
    if unsorted:
        order = np.argsort(P[:, 0], kind="mergesort")
        for j in range(m):
            i = j * step
            d[j] = abs(P[order[i], 1] - 2.0 * P[order[i + 1], 1] + P[order[i + 2], 1])
    else:
        for j in range(m):
            i = j * step
            d[j] = abs(P[i, 1] - 2.0 * P[i + 1, 1] + P[i + 2, 1])
    top = m - 1
    k50 = int(0.5 * top)
    k25 = int(0.25 * top)
    k10 = int(0.1 * top)
    a = np.partition(d, k50)
    v50 = a[k50]
    b = np.partition(a[: k50 + 1], k25)
    v25 = b[k25]
    c = np.partition(b[: k25 + 1], k10)
    v10 = c[k10]
    scale = 1.0 / math.sqrt(6.0)
    med = v50 / ABS_NORMAL_Q50 * scale
    if v10 > 0.0:
        return v10 / ABS_NORMAL_Q10 * scale, med
    if v25 > 0.0:
        return v25 / ABS_NORMAL_Q25 * scale, med
    return med, med


@njit(**_JIT)
def _band_hist(fr, prm, scale, step, hist):
    """``hist[b]`` += 1 for every ``step``-th working point whose |orthogonal distance| to
    ``prm`` (as :func:`_score_mask` measures it: exact for line and circle, first order for a
    polynomial) times ``scale`` falls in bin b < BAND_BINS; returns their count. One loop per
    family, its coefficients hoisted."""
    U = fr.U
    Z = fr.Z
    n = U.shape[0]
    cnt = 0
    if fr.family == FAMILY_LINE:
        a, b, c = prm[0], prm[1], prm[2]
        for k in range(0, n, step):
            q = abs(a * U[k] + b * Z[k] - c) * scale
            if q < BAND_BINS:
                hist[int(q)] += 1
                cnt += 1
    elif fr.family == FAMILY_CIRCLE:
        xc, zc, r = prm[0], prm[1], prm[2]
        for k in range(0, n, step):
            dx = U[k] - xc
            dz = Z[k] - zc
            q = abs(math.sqrt(dx * dx + dz * dz) - r) * scale
            if q < BAND_BINS:
                hist[int(q)] += 1
                cnt += 1
    else:
        c0, c1, c2, c3, c4, c5, c6 = _sextic(prm, fr.deg)
        si = fr.inv_s
        g1 = c1 * si
        g2 = 2.0 * c2 * si
        g3 = 3.0 * c3 * si
        g4 = 4.0 * c4 * si
        g5 = 5.0 * c5 * si
        g6 = 6.0 * c6 * si
        for k in range(0, n, step):
            u = U[k]
            p = (((((c6 * u + c5) * u + c4) * u + c3) * u + c2) * u + c1) * u + c0
            d = ((((g6 * u + g5) * u + g4) * u + g3) * u + g2) * u + g1
            v = Z[k] - p
            q = abs(v) * scale / math.sqrt(1.0 + d * d)
            if q < BAND_BINS:
                hist[int(q)] += 1
                cnt += 1
    return cnt


@njit(**_JIT)
def _band_noise(fr, prm, band, hist, sub):
    """Noise sigma from the residuals to ``prm`` within ``band`` of it
    (``threshold.band_sigma``): of a strided subsample of at most ``sub`` points, the median of
    those |r| - read from a histogram of BAND_BINS bins over the band (a pass without
    allocation or selection; the median to 1/BAND_BINS of the band, 0.5 % of sigma for a right
    threshold) - matched to a Gaussian's truncated at the band. NaN with fewer than 5 in it."""
    n = fr.U.shape[0]
    if not band > 0.0:
        return math.nan
    step = max(1, n // sub)
    for j in range(BAND_BINS):
        hist[j] = 0
    scale = BAND_BINS / band
    cnt = _band_hist(fr, prm, scale, step, hist)
    if cnt < 5:
        return math.nan
    want = cnt // 2               # (the order statistic np.partition(a, cnt // 2) picks)
    below = 0
    j = 0
    while below + hist[j] <= want:
        below += hist[j]
        j += 1
    med = (j + (want - below + 0.5) / hist[j]) / scale
    rho = med / band
    if rho >= TRUNC_RHO_ASC[-1]:
        return band / TRUNC_C_ASC[-1]
    if rho <= TRUNC_RHO_ASC[0]:
        return rho * band / ABS_NORMAL_Q50
    return band / np.interp(rho, TRUNC_RHO_ASC, TRUNC_C_ASC)


@njit(**_JIT)
def _degenerate_circle(prm, lp):
    """A degenerate circle (``models.Circle.degeneracy``) in the working frame: its radius
    dwarfs the profile, or it does not span the profile's x (points beside it would get
    distances to its far side)."""
    return prm[2] > lp.rmax or prm[0] - prm[2] > lp.ulo or prm[0] + prm[2] < lp.uhi


@njit(**_JIT)
def _circle_bounds(fr, opts):
    """``(rmax, ulo, uhi)``: a circle hypothesis is degenerate with a radius above ``rmax``
    (``opts[O_DEG_RADIUS]`` x the diagonal of the points' bounding box) or an x-extent that
    leaves more than ``opts[O_DEG_SIDE]`` of the points beside it on either side (its extent
    must reach the working x ``ulo`` and ``uhi``, those order statistics)."""
    U = fr.U
    Z = fr.Z
    n = U.shape[0]
    ulo_x = math.inf
    uhi_x = -math.inf
    zlo = math.inf
    zhi = -math.inf
    for i in range(n):
        ulo_x = min(ulo_x, U[i])
        uhi_x = max(uhi_x, U[i])
        zlo = min(zlo, Z[i])
        zhi = max(zhi, Z[i])
    rmax = opts[O_DEG_RADIUS] * math.hypot(uhi_x - ulo_x, zhi - zlo)
    k = int(opts[O_DEG_SIDE] * n)
    if k == 0:
        return rmax, ulo_x, uhi_x
    a = np.partition(U, k)
    ulo = a[k]
    b = np.partition(U, n - 1 - k)
    return rmax, ulo, b[n - 1 - k]


@njit(**_JIT)
def _setup(opts, thr, P, ws):
    """The working frame of a fit (:data:`Frame`) over ``ws``, and ``(cx, cz, s, unsorted)``:
    line and circle relative to the first point; a polynomial centred at the middle of its x
    range and scaled to [-1, 1] (the end points' x for a profile in x order). ``unsorted``: the
    descents in x, -1 when a coordinate is not finite."""
    family = int(opts[O_FAMILY])
    deg = int(opts[O_DEG])
    n = P.shape[0]
    cx = P[0, 0]
    cz = P[0, 1]
    s = 1.0
    if family == FAMILY_POLY:
        xa = P[0, 0]
        xb = P[n - 1, 0]
        cx = 0.5 * (xa + xb)
        s = 0.5 * (xb - xa)
    U = ws.U[:n]
    Z = ws.Z[:n]
    U32 = ws.U32[:n]
    Z32 = ws.Z32[:n]
    unsorted = _frame(P, cx, cz, 1.0 / s if s > 1e-9 else 1.0, U, Z, U32, Z32)
    if unsorted >= 0 and family == FAMILY_POLY and (unsorted > n // 100 or not s > 1e-9):
        # (a few clutter points out of x order leave the end points' x a fine centre and scale:
        # |u| may then exceed 1 a little, which costs the normal equations nothing)
        ulo = math.inf
        uhi = -math.inf
        for i in range(n):
            ulo = min(ulo, P[i, 0])
            uhi = max(uhi, P[i, 0])
        cx = 0.5 * (ulo + uhi)
        s = max(0.5 * (uhi - ulo), 1e-9)
        _frame(P, cx, cz, 1.0 / s, U, Z, U32, Z32)
    refine = opts[O_REFINE] != 0.0
    steps = int(opts[O_LO_STEPS]) if refine else 0
    fr = Frame(family, deg, 1.0 / s, U, Z, U32, Z32, thr * thr, opts[O_MSAC] != 0.0, steps,
               refine)
    return fr, (cx, cz, s, unsorted)


@njit(**_JIT)
def _to_working(fr, init, geo, best):
    """A model in absolute parameters (``init``) into the working frame: ``best``."""
    cx, cz, s, _ = geo
    if fr.family == FAMILY_LINE:
        best[0] = init[0]
        best[1] = init[1]
        best[2] = init[2] - init[0] * cx - init[1] * cz
    elif fr.family == FAMILY_CIRCLE:
        best[0] = init[0] - cx
        best[1] = init[1] - cz
        best[2] = init[2]
    else:
        # Taylor shift of sum a_j (x - x0)**j to the variable u, x = cx + s u (Horner on
        # polynomials in u: multiply by (cx - x0) + s u, add a_j).
        deg = fr.deg
        shift = cx - init[deg + 1]
        for j in range(deg + 1):
            best[j] = 0.0
        for j in range(deg, -1, -1):
            for jj in range(deg, 0, -1):
                best[jj] = best[jj] * shift + best[jj - 1] * s
            best[0] = best[0] * shift + init[j]
        best[0] -= cz


@njit(**_JIT)
def _search(fr, lp, dr, best, cand, mask, st, pre):
    """The hypothesis loop: draw a minimal sample (from the previous model's inliers in
    ``mask`` when ``lp.pool_mask``), fit it, pre-test it on the subsample (Hoeffding), score it
    in float32 (the truncated cost only) and keep it when it beats the best, updating t_max from
    its inlier ratio, until ``t_max`` hypotheses have been drawn. ``st`` = (iterations, t_max,
    best32, have, best_cnt) on entry; returns (iterations, t_max, degenerate, best32, have,
    improved)."""
    iters, t_max, best32, have, best_cnt = st
    n = fr.U.shape[0]
    m_sub = dr.Us.shape[0]
    k = lp.k
    no_pool = np.empty(0, np.int64)
    n_degen = 0
    improved = False
    while iters < t_max:
        iters += 1
        if lp.pool_mask:
            _draw_inliers(dr.rs, mask, best_cnt, lp.ns, dr.idx, lp.spread)
        else:
            _draw(dr.rs, n, no_pool, lp.ns, dr.idx, lp.spread, dr.order)
        if not _from_sample(fr, dr.idx, lp.ns, cand, dr.A, dr.rhs) or not _finite_params(cand, k):
            n_degen += 1
            continue
        if fr.family == FAMILY_CIRCLE and _degenerate_circle(cand, lp):
            n_degen += 1
            continue
        if lp.use_pretest and have:
            # Pre-test (Hoeffding, per-point costs in [0, t**2]): a hypothesis whose cost on the
            # subsample exceeds the best's share by PRETEST_SIGMAS * sqrt(m) * t**2 is worse
            # on all points with probability > 1 - exp(-2 PRETEST_SIGMAS**2) = 1 - 4e-6.
            cs, _ = _cost32(fr.family, cand, fr.deg, fr.inv_s, dr.Us, dr.Zs, fr.t2, fr.msac)
            if cs > best32 * (m_sub / n) + lp.margin:
                continue
        c, m = _cost32(fr.family, cand, fr.deg, fr.inv_s, fr.U32, fr.Z32, fr.t2, fr.msac)
        _pf(pre)
        if not c < best32:
            continue
        # A new best: its float32 inlier count updates t_max. Its mask is written at the end,
        # for the winner only.
        best32 = c
        have = True
        improved = True
        for j in range(k):
            best[j] = cand[j]
        if not lp.pool_mask:
            t_max = min(lp.max_trials, _t_max(lp.log1mp, m / n, lp.ns, lp.max_trials))
    return iters, t_max, n_degen, best32, have, improved


@njit(**_JIT)
def _warm_start(fr, init, geo, best, mask, ws, pre):
    """The previous section's model ``init`` (absolute) as the first hypothesis: into the
    working frame, then (with refinement) a refit on a wide band and the local optimisation, or
    its mask pass. Returns (cost, inliers, refits)."""
    _to_working(fr, init, geo, best)
    ls = LS(ws.lo[: best.shape[0]], ws.lo_mask[: fr.U.shape[0]], ws.A, ws.rhs, ws.Sl)
    if fr.refine:
        # A previous section's model is often a few thresholds off: refit on a wide band
        # first, and keep that when it is not worse than the previous model (so the previous
        # model's own mask pass is needed only when it wins).
        cost, cnt, r = _polish_start(fr, best, mask, WIDE, ws.Sb, ls, pre, fr.steps > 0)
        cost, cnt, r2 = _local_opt(fr, best, mask, (cost, cnt), ws.Sb, ls, pre,
                                   fr.family != FAMILY_LINE)
        return cost, cnt, r + r2
    cost, cnt = _score_mask(fr, best, fr.t2, mask, ws.Sb)
    return cost, cnt, 0


@njit(**_JIT)
def _final_polish(fr, best, mask, ws, pre):
    """The polish of a winner from the hypothesis loop: the first step from its float32 mask
    (circle, polynomial; a polynomial on a wide band - from spread samples it can be a few
    thresholds off at the ends) or its float64 mask pass (line), then the local optimisation.
    Returns (cost, inliers, refits)."""
    ls = LS(ws.lo[: best.shape[0]], ws.lo_mask[: fr.U.shape[0]], ws.A, ws.rhs, ws.Sl)
    refits = 0
    if fr.refine and fr.family != FAMILY_LINE:
        cost, cnt, refits = _polish_start(fr, best, mask,
                                          WIDE if fr.family == FAMILY_POLY else 0.0, ws.Sb, ls,
                                          pre, fr.steps > 0)
    else:
        cost, cnt = _score_mask(fr, best, fr.t2, mask, ws.Sb)
    if fr.refine:
        cost, cnt, r = _local_opt(fr, best, mask, (cost, cnt), ws.Sb, ls, pre,
                                  fr.family != FAMILY_LINE)
        refits += r
    return cost, cnt, refits


@njit(**_JIT)
def _absolute(fr, best, mask, cnt, geo, out):
    """The result vector ``out`` of :func:`_run`: the model back in absolute parameters, then the
    inliers' x extent and z at its two ends (on a profile in x order the first and last inliers,
    otherwise the extremes of a pass), and a circle's arc."""
    cx, cz, s, unsorted = geo
    family = fr.family
    U = fr.U
    Z = fr.Z
    n = U.shape[0]
    k = best.shape[0]
    nout = k + 1 if family == FAMILY_POLY else k
    ilo = ihi = jlo = jhi = 0.0
    first = 0
    last = n - 1
    if cnt > 0:
        if unsorted == 0:
            while not mask[first]:
                first += 1
            while not mask[last]:
                last -= 1
        else:
            # the extreme x (one vectorised pass over the keys of U), then where they are: the
            # first inlier at the smallest x, the last at the largest
            B = U.view(np.int64)
            klo, khi = _masked_key_range(B, mask)
            while not (mask[first] and _key(B[first]) == klo):
                first += 1
            while not (mask[last] and _key(B[last]) == khi):
                last -= 1
        ilo = U[first] * s + cx
        ihi = U[last] * s + cx
        jlo = Z[first] + cz
        jhi = Z[last] + cz
    out[nout] = ilo
    out[nout + 1] = ihi
    out[nout + 2] = jlo
    out[nout + 3] = jhi
    if family == FAMILY_LINE:
        out[0] = best[0]
        out[1] = best[1]
        out[2] = best[2] + best[0] * cx + best[1] * cz
    elif family == FAMILY_CIRCLE:
        out[0] = best[0] + cx
        out[1] = best[1] + cz
        out[2] = best[2]
        ok, a0, a1 = _arc_ends(U, Z, mask, best[0], best[1], first, last, cnt)
        out[nout + 4] = 1.0 if ok else 0.0
        out[nout + 5] = a0
        out[nout + 6] = a1
    else:
        f = 1.0
        for j in range(k):
            out[j] = best[j] * f
            f *= fr.inv_s
        out[0] += cz
        out[k] = cx


@njit(**_JIT)
def _run(opts, thr, seed, P, init, mask, pre, ws):
    """The adaptive MSAC/RANSAC loop on profile points ``P`` at threshold ``thr``.

    ``opts``: the options vector (``O_*``); ``seed``: the sampler's; ``init``: a previous
    model in absolute parameters (the layout of ``params``; empty: none), scored first and, when
    it still describes the section, the pool its samples come from; ``mask``: out, the
    inliers; ``pre``: the next section to prefetch between passes; ``ws``: the working arrays
    (:func:`_workspace`, for at least N points).

    Returns ``(status, params, iterations, t_max, cost, n_inliers, n_degenerate, n_refits,
    noise)``: ``params`` the absolute parameters - line ``(a, b, rho)`` with ``a x + b z =
    rho``; circle ``(xc, zc, r)``; polynomial ``(a_0 .. a_d, x0)`` with ``z = sum a_k (x -
    x0)**k`` - then the inliers' x extent and z at its two ends ``(xmin, xmax, z(xmin),
    z(xmax))`` (zeros without inliers; a circle then its arc ``(ok, start, end)``); ``noise``
    the sigma of the residuals in a band of ``opts[O_BAND]`` thresholds (:func:`_band_noise`).
    """
    n = P.shape[0]
    family = int(opts[O_FAMILY])
    deg = int(opts[O_DEG])
    ns = 2 if family == FAMILY_LINE else (3 if family == FAMILY_CIRCLE else deg + 1)
    k = deg + 1 if family == FAMILY_POLY else 3
    nout = k + 1 if family == FAMILY_POLY else k
    out = np.zeros(nout + 4 + (3 if family == FAMILY_CIRCLE else 0))
    fr, geo = _setup(opts, thr, P, ws)
    if geo[3] < 0:
        return NOT_FINITE, out, 0, 0, math.inf, 0, 0, 0, math.nan
    _pf(pre)
    max_trials = int(opts[O_MAX_TRIALS])
    log1mp = opts[O_LOG1MP]
    spread = opts[O_SPREAD] != 0.0
    m_sub = min(n, PRETEST_POINTS)
    order = np.empty(0, np.int64)
    if spread and geo[3] > n // 100:
        # Spread samples keep their distance in index; on a profile in x order up to a few
        # clutter points (< 1 %) that is their distance in x, otherwise sample in x order.
        order = np.argsort(fr.U)
    best = ws.best[:k]
    _fill(best, 0.0)
    _seed(ws.rs, seed)
    iters = 0
    n_refits = 0
    t_max = max_trials
    pool_mask = False
    best_cost = math.inf
    best_cnt = 0
    if init.shape[0] > 0:
        iters = 1
        best_cost, best_cnt, n_refits = _warm_start(fr, init, geo, best, mask, ws, pre)
        if best_cnt >= ns and best_cnt >= MIN_POOL_RATIO * n:
            # Sample near the (refined) previous model: from its inliers. A sample from this
            # pool is all-inlier with probability 1, so t_max asks for one more hypothesis, a
            # check that no better model sits in the pool.
            pool_mask = True
            t_max = min(max_trials, iters + 1)
        else:
            # The previous model does not describe this section: sample globally, keeping it
            # as the model to beat.
            t_max = min(max_trials, iters + _t_max(log1mp, best_cnt / n, ns, max_trials))
    # An evenly spaced subsample for the pre-test of each hypothesis (see PRETEST_POINTS); not
    # when sampling from a previous model's inliers (one hypothesis: nothing to save).
    use_pretest = n >= 4 * m_sub and not pool_mask
    Us = ws.Us[: m_sub if use_pretest else 0]
    Zs = ws.Zs[: m_sub if use_pretest else 0]
    if use_pretest:
        for i in range(m_sub):
            j = (i * n) // m_sub
            Us[i] = fr.U32[j]
            Zs[i] = fr.Z32[j]
    margin = PRETEST_SIGMAS * math.sqrt(m_sub) * (thr * thr if fr.msac else 1.0)
    rmax, ulo, uhi = _circle_bounds(fr, opts) if family == FAMILY_CIRCLE else (0.0, 0.0, 0.0)
    lp = Loop(ns, k, spread, log1mp, max_trials, margin, use_pretest, pool_mask, rmax, ulo, uhi)
    dr = Draw(ws.rs, ws.idx[:ns], order, Us, Zs, ws.A, ws.rhs)
    # (what the pool's hypotheses are compared with: the warm start's float64 cost, equal in
    # float32 to ~1e-7, and a hypothesis from a minimal sample of the inliers does not come
    # that close)
    iters, t_max, n_degen, _, have, improved = _search(
        fr, lp, dr, best, ws.cand[:k], mask, (iters, t_max, best_cost, init.shape[0] > 0,
                                               best_cnt), pre)
    if not have:
        _fill(mask, False)
        return OK, out, iters, t_max, math.inf, 0, n_degen, n_refits, math.nan
    winner = best.copy()
    if improved:
        # (otherwise the warm start is the winner, scored and polished already)
        best_cost, best_cnt, r = _final_polish(fr, best, mask, ws, pre)
        n_refits += r
    if family == FAMILY_CIRCLE and _degenerate_circle(best, lp):
        # The polish (or a previous section's model) left the sound circles: back to the
        # hypothesis loop's winner, unpolished, or no model at all.
        if not (improved and not _degenerate_circle(winner, lp)):
            _fill(mask, False)
            return OK, out, iters, t_max, math.inf, 0, n_degen, n_refits, math.nan
        _copy(best, winner)
        best_cost, best_cnt = _score_mask(fr, best, fr.t2, mask, ws.Sb)
    _pf(pre)
    _absolute(fr, best, mask, best_cnt, geo, out)
    _pf(pre)
    noise = _band_noise(fr, best, opts[O_BAND] * thr, ws.hist, int(opts[O_NOISE_SUB]))
    return OK, out, iters, t_max, best_cost, best_cnt, n_degen, n_refits, noise


@njit(**_JIT)
def _arc_ends(U, Z, mask, xc, zc, first, last, cnt):
    """:func:`_arc`, shortcut for a sensor's view: when every inlier lies above the centre (or
    every one below), the angle is monotonic in x and the arc ends are the inliers of smallest
    and largest x (``first``, ``last``), so one counting pass replaces the arc's two passes."""
    if cnt == 0:
        return False, 0.0, 0.0
    up = 0
    down = 0
    for i in range(U.shape[0]):
        inl = mask[i]
        dz = Z[i] - zc
        up += 1 if (inl and dz > 0.0) else 0
        down += 1 if (inl and dz < 0.0) else 0
    two_pi = 2.0 * math.pi
    if up == cnt or down == cnt:
        af = math.atan2(Z[first] - zc, U[first] - xc) % two_pi
        al = math.atan2(Z[last] - zc, U[last] - xc) % two_pi
        # upper half: angle decreases with x (start at the last point); lower half: increases
        return (True, al, af) if up == cnt else (True, af, al)
    return _arc(U, Z, mask, xc, zc)


@njit(**_JIT)
def _arc(U, Z, mask, xc, zc):
    """``(ok, start, end)``: the arc (angles, rad, ``0 <= start < 2 pi``, ``end > start``) the
    inliers of a circle centred at ``(xc, zc)`` cover, as ``Circle._fit_arc`` defines it (the
    complement of the largest angular gap); ``ok`` False when the inliers are not within an open
    half-plane through the centre (then the caller runs ``_fit_arc``).

    Inside the half-plane ``dot(p - c, m) > 0`` (m: the inliers' mean direction) the angle from
    m is ``atan(cross / dot)``, monotonic in the ratio: two branch-free passes and two atan
    calls instead of an arctan2 per point and a sort.
    """
    n = U.shape[0]
    mx = 0.0
    mz = 0.0
    cnt = 0
    for i in range(n):
        w = 1.0 if mask[i] else 0.0
        mx += w * (U[i] - xc)
        mz += w * (Z[i] - zc)
        cnt += 1 if mask[i] else 0
    if cnt == 0 or (mx == 0.0 and mz == 0.0):
        return False, 0.0, 0.0
    tlo = math.inf
    thi = -math.inf
    behind = 0
    for i in range(n):
        inl = mask[i]
        dx = U[i] - xc
        dz = Z[i] - zc
        dot = dx * mx + dz * mz
        cr = mx * dz - mz * dx
        behind += 1 if (inl and not dot > 0.0) else 0
        t = cr / dot if dot > 0.0 else 0.0
        tlo = min(tlo, t if inl else math.inf)
        thi = max(thi, t if inl else -math.inf)
    if behind:
        return False, 0.0, 0.0
    two_pi = 2.0 * math.pi
    base = math.atan2(mz, mx)
    a0 = math.atan(tlo)
    start = (base + a0) % two_pi
    return True, start, start + (math.atan(thi) - a0)


@njit(**_JIT)
def _next_section(P3, counts, i):
    """Section ``i + 1`` of a sweep as a flat array (empty after the last)."""
    j = min(i + 1, P3.shape[0] - 1)
    return P3[j].reshape(-1)[: 2 * counts[j] if i + 1 < P3.shape[0] else 0]


# Status codes of ``fit_sweep`` per profile (besides OK and NOT_FINITE).
FAILED = 2


@njit(**_JIT)
def _store(i, res, cold, params_out, fstats, istats):
    """Section ``i``'s result (``_fit``'s tuple) into the sweep's outputs."""
    _copy(params_out[i], res[1])
    fstats[i, F_THRESHOLD] = res[9]
    fstats[i, F_COST] = res[4]
    fstats[i, F_NOISE] = res[8]
    istats[i, I_ITERS] = res[2]
    istats[i, I_TMAX] = res[3]
    istats[i, I_NINL] = res[5]
    istats[i, I_NDEGEN] = res[6]
    istats[i, I_NREFITS] = res[7]
    istats[i, I_COLD] = 1 if cold else 0


@njit(**_JIT)
def fit_sweep(opts, P3, counts, seeds, params_out, fstats, istats, mask_out):
    """Fit a sweep of sections, each starting from the previous section's model (tracking).

    The rules of :class:`deburr_lab.fit.Tracker`, in one compiled loop: section ``i`` is
    ``P3[i, :counts[i]]``; a warm fit (the last good model as ``init``, seed ``seeds[i, 0]``)
    is kept when it succeeds with an inlier ratio >= ``opts[O_ACCEPT]`` x the last good one;
    otherwise a cold fit (seed ``seeds[i, 1]``) runs too and the better score of the successful
    ones wins. A fit succeeds with at least ``opts[O_MIN_INL]`` inliers. Each section has its
    own threshold, ``fstats[i, F_THRESHOLD]`` - NaN: the automatic one, estimated on that
    section (:func:`_fit_auto`) for its warm and its cold fit. ``opts[O_HAS_INIT]``: the sweep
    continues a tracker whose last good model is at ``opts[O_INIT:]`` with inlier ratio
    ``opts[O_RATIO0]``.

    Outputs per section: ``params_out[i]`` the ``params`` of :func:`_run`; ``fstats[i]`` the
    threshold used, the cost and the noise (``F_*``); ``istats[i]`` = (status, iterations,
    t_max, n_inliers, n_degenerate, n_refits, cold) (``I_*``; status OK, NOT_FINITE or FAILED;
    cold 1 when the cold fit's result was kept or was the only one run); ``mask_out[i,
    :counts[i]]`` the inliers.
    """
    family = int(opts[O_FAMILY])
    deg = int(opts[O_DEG])
    accept = opts[O_ACCEPT]
    min_inl = int(opts[O_MIN_INL])
    kv = _kernel_len(family, deg)
    n_prof = P3.shape[0]
    prev = np.zeros(params_out.shape[1])
    have_prev = opts[O_HAS_INIT] != 0.0
    prev_ratio = opts[O_RATIO0]
    if have_prev:
        for j in range(kv):
            prev[j] = opts[O_INIT + j]
    m_max = P3.shape[1]
    spare = np.empty(m_max, np.bool_)
    ns = 2 if family == FAMILY_LINE else (3 if family == FAMILY_CIRCLE else deg + 1)
    ws = _workspace(m_max)
    none = np.empty(0)
    solo = Pre(none, np.zeros(1, np.int64))
    for i in range(n_prof):
        n = counts[i]
        P = P3[i, :n]
        mask = mask_out[i, :n]
        _fill(mask, False)
        thr = fstats[i, F_THRESHOLD]
        fstats[i, F_COST] = math.inf
        fstats[i, F_NOISE] = math.nan
        if n < max(ns, min_inl):
            istats[i, I_STATUS] = FAILED
            continue
        warm_ok = False
        warm_cost = math.inf
        if have_prev:
            pre = Pre(_next_section(P3, counts, i), np.zeros(1, np.int64))
            res = _fit(opts, thr, seeds[i, 0], P, prev[:kv], mask, pre, ws)
            if res[0] == NOT_FINITE:
                istats[i, I_STATUS] = NOT_FINITE
                continue
            warm_ok = res[5] >= min_inl and math.isfinite(res[4])
            if warm_ok:
                _store(i, res, False, params_out, fstats, istats)
                istats[i, I_STATUS] = OK
                warm_cost = res[4]
                if res[5] / n >= accept * prev_ratio:  # (Tracker.fit's test, to the bit)
                    _copy(prev, res[1])
                    prev_ratio = res[5] / n
                    continue
        cmask = spare[:n]
        res = _fit(opts, thr, seeds[i, 1], P, none, cmask, solo, ws)
        if res[0] == NOT_FINITE:
            istats[i, I_STATUS] = NOT_FINITE
            continue
        cold_ok = res[5] >= min_inl and math.isfinite(res[4])
        if not (warm_ok and (not cold_ok or warm_cost <= res[4])):
            _copy(mask, cmask)
            _store(i, res, True, params_out, fstats, istats)
            istats[i, I_STATUS] = OK if cold_ok else FAILED
        if istats[i, I_STATUS] == OK:
            _copy(prev, params_out[i])
            prev_ratio = istats[i, I_NINL] / n
            have_prev = True


# ------------------------------------------------------------------------- Python entries
def options(family, deg, threshold, log1mp, max_trials, msac, refine, spread, lo_steps,
            seed=0, accept=0.0, min_inl=0, init=None, ratio0=0.0):
    """The options vector of :func:`fit_one` / :func:`fit_sweep` (``O_*`` slots); ``threshold``
    None or NaN: automatic; ``init``: a model (kernel vector) a sweep continues from."""
    opts = [float(family), float(deg), math.nan if threshold is None else float(threshold),
            float(log1mp), float(max_trials), float(bool(msac)), float(bool(refine)),
            float(bool(spread)), float(lo_steps), float(seed), float(accept), float(min_inl),
            0.0, float(ratio0), BAND_FACTOR, THRESHOLD_SIGMAS, THRESHOLD_CAP, THRESHOLD_SETTLE,
            THRESHOLD_FLOOR, float(MAX_THRESHOLD_ROUNDS), float(NOISE_SUBSAMPLE),
            DEGENERATE_RADIUS_FACTOR, DEGENERATE_SIDE, float(FIRST_ROUND_TRIALS)]
    opts += [0.0] * (O_SIZE - O_INIT)
    if init is not None:
        opts[O_HAS_INIT] = 1.0
        opts[O_INIT:O_INIT + len(init)] = [float(v) for v in init]
    return np.array(opts)


def run(family, P, deg, threshold, log1mp, max_trials, msac, refine, seed, spread, init, has_init,
        lo_steps, mask):
    """The earlier positional entry point (``engine/fast.py`` calls it): :func:`fit_one` with
    these options, returning ``(status, params, iterations, t_max, cost, n_inliers,
    n_degenerate, n_refits)``; ``threshold`` None: automatic."""
    opts = options(family, deg, threshold, log1mp, max_trials, msac, refine, spread, lo_steps,
                   seed % 2**32)
    res = fit_one(opts, P, init if has_init else _NO_INIT, mask)
    return res[:8]


def run_track(family, P3, counts, deg, threshold, log1mp, max_trials, msac, refine, seeds, spread,
              lo_steps, accept, min_inl, params_out, cost_out, stats_out, mask_out, init0, have0,
              ratio0):
    """The earlier positional entry point (``engine/fast.py`` calls it): :func:`fit_sweep` at
    one threshold for every section (None: each section's automatic one), the costs into
    ``cost_out``."""
    opts = options(family, deg, threshold, log1mp, max_trials, msac, refine, spread, lo_steps,
                   accept=accept, min_inl=min_inl, init=init0 if have0 else None, ratio0=ratio0)
    fstats = np.empty((P3.shape[0], F_SIZE))
    fstats[:, F_THRESHOLD] = math.nan if threshold is None else float(threshold)
    fit_sweep(opts, P3, counts, seeds, params_out, fstats, stats_out, mask_out)
    cost_out[:] = fstats[:, F_COST]


_NO_INIT = np.empty(0)
