"""Compiled numpy SeedSequence and PCG64 draws (numba, cached on disk); imported by
:mod:`deburr_lab.seeds` only.

:func:`spawn_draws` computes, for spawned SeedSequences (``SeedSequence(entropy, spawn_key=key)``,
what ``Generator.spawn`` makes), the
first raw 64-bit draws of their PCG64 generators - ``child.bit_generator.random_raw(d)`` - for any
spawn keys (children, grandchildren) without building the SeedSequence and Generator objects (~20-45 us each, more than a tracked fit). The
algorithms are numpy's (``numpy/random/bit_generator.pyx``: ``mix_entropy``, ``generate_state``;
``pcg64.h``: ``pcg_setseq_128_srandom_r``, the XSL-RR output); ``tests/test_seeds.py`` checks the
draws against numpy's own.
"""
import numpy as np
from numba import njit

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

_U32 = np.uint64(0xFFFFFFFF)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
# SeedSequence's hash constants (numpy/random/bit_generator.pyx)
_INIT_A = np.uint64(0x43B0D7E5)
_MULT_A = np.uint64(0x931E8875)
_INIT_B = np.uint64(0x8B51F9DD)
_MULT_B = np.uint64(0x58F38DED)
_MIX_L = np.uint64(0xCA01F9DD)
_MIX_R = np.uint64(0x4973F715)
# PCG64's 128-bit multiplier (pcg64.h: PCG_DEFAULT_MULTIPLIER_HIGH, _LOW)
_PCG_MULT_HI = np.uint64(2549297995355413924)
_PCG_MULT_LO = np.uint64(4865540595714422341)
POOL_SIZE = 4


@njit(**_JIT)
def _hashmix(value, hc):
    value = value ^ hc[0]
    hc[0] = (hc[0] * _MULT_A) & _U32
    value = (value * hc[0]) & _U32
    return value ^ (value >> _S16)


@njit(**_JIT)
def _mix(x, y):
    r = (_MIX_L * x - _MIX_R * y) & _U32
    return r ^ (r >> _S16)


@njit(**_JIT)
def _mul64(a, b):
    """Full 128-bit product of two uint64: ``(hi, lo)``."""
    a0 = a & _U32
    a1 = a >> _S32
    b0 = b & _U32
    b1 = b >> _S32
    p00 = a0 * b0
    p01 = a0 * b1
    p10 = a1 * b0
    p11 = a1 * b1
    mid = (p00 >> _S32) + (p01 & _U32) + (p10 & _U32)
    lo = (p00 & _U32) | ((mid & _U32) << _S32)
    hi = p11 + (p01 >> _S32) + (p10 >> _S32) + (mid >> _S32)
    return hi, lo


@njit(**_JIT)
def _pcg_step(s_hi, s_lo, i_hi, i_lo):
    """``state * MULT + inc`` mod 2**128."""
    hi, lo = _mul64(s_lo, _PCG_MULT_LO)
    hi = hi + s_lo * _PCG_MULT_HI + s_hi * _PCG_MULT_LO
    lo2 = lo + i_lo
    carry = np.uint64(1) if lo2 < lo else np.uint64(0)
    return hi + i_hi + carry, lo2


@njit(**_JIT)
def _pool(entropy, n_entropy):
    """SeedSequence's ``mix_entropy``: the 4-word pool of the assembled entropy words."""
    hc = np.empty(1, np.uint64)
    hc[0] = _INIT_A
    pool = np.empty(POOL_SIZE, np.uint64)
    for i in range(POOL_SIZE):
        pool[i] = _hashmix(entropy[i] if i < n_entropy else np.uint64(0), hc)
    for s in range(POOL_SIZE):
        for d in range(POOL_SIZE):
            if s != d:
                pool[d] = _mix(pool[d], _hashmix(pool[s], hc))
    for s in range(POOL_SIZE, n_entropy):
        for d in range(POOL_SIZE):
            pool[d] = _mix(pool[d], _hashmix(entropy[s], hc))
    return pool


@njit(**_JIT)
def _draws(pool, out):
    """``generate_state(4, uint64)`` of the pool, PCG64 seeded with it, ``random_raw`` into out."""
    hb = _INIT_B
    st = np.empty(8, np.uint64)
    for i in range(8):
        v = pool[i % POOL_SIZE] ^ hb
        hb = (hb * _MULT_B) & _U32
        v = (v * hb) & _U32
        st[i] = v ^ (v >> _S16)
    v0 = st[0] | (st[1] << _S32)
    v1 = st[2] | (st[3] << _S32)
    v2 = st[4] | (st[5] << _S32)
    v3 = st[6] | (st[7] << _S32)
    # pcg64_set_seed: state (v0, v1), increment ((v2, v3) << 1) | 1; srandom: step, add, step.
    i_hi = (v2 << np.uint64(1)) | (v3 >> np.uint64(63))
    i_lo = (v3 << np.uint64(1)) | np.uint64(1)
    s_hi, s_lo = _pcg_step(np.uint64(0), np.uint64(0), i_hi, i_lo)
    lo = s_lo + v1
    carry = np.uint64(1) if lo < s_lo else np.uint64(0)
    s_hi = s_hi + v0 + carry
    s_lo = lo
    s_hi, s_lo = _pcg_step(s_hi, s_lo, i_hi, i_lo)
    for k in range(out.shape[0]):
        s_hi, s_lo = _pcg_step(s_hi, s_lo, i_hi, i_lo)
        x = s_hi ^ s_lo
        r = s_hi >> np.uint64(58)
        out[k] = (x >> r) | (x << ((np.uint64(64) - r) & np.uint64(63)))


@njit(**_JIT)
def spawn_draws(run, keys, out):
    """``out[j] = Generator(PCG64(SeedSequence(entropy, spawn_key=keys[j]))).bit_generator
    .random_raw(out.shape[1])``, ``run`` being the entropy's 32-bit words padded with zeros to
    the pool size (numpy pads a spawned sequence's entropy so); each key word < 2**32."""
    nr = run.shape[0]
    nk = keys.shape[1]
    ent = np.empty(nr + nk, np.uint64)
    for q in range(nr):
        ent[q] = run[q]
    for j in range(out.shape[0]):
        for q in range(nk):
            ent[nr + q] = keys[j, q]
        _draws(_pool(ent, nr + nk), out[j])


@njit(**_JIT)
def pcg64_draws(w0, w1, n_words, out):
    """``out[:] = default_rng(seed).bit_generator.random_raw(len(out))`` for ``0 <= seed <
    2**64`` given as its 32-bit words ``w0`` (low), ``w1`` and their count (1 or 2)."""
    ent = np.zeros(2, np.uint64)
    ent[0] = w0
    ent[1] = w1
    _draws(_pool(ent, n_words), out)
