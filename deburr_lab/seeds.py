"""Per-profile seeds of a batch, as the engine's callers have always drawn them.

Two schemes are in use, and a batch keeps the one its caller asked for, so that a scan, a plan and
a sweep give the results they gave before the engine was one:

- ``Seeds.ints(values)``: profile ``i`` is seeded with the int ``values[i]`` (``process_scan``:
  ``default_rng(rng).integers(0, 2**32, size=n)``, one draw for the scan; the int seeds the
  compiled sampler directly, so a tracked profile's warm and cold fits use the same seed);
- ``Seeds.spawned(rng, n)``: profile ``i`` gets child ``i`` of ``default_rng(rng).spawn(n)``
  (plans and sweeps; a plan region ``k`` of profile ``i`` the grandchild ``(i, k)``); a fit
  draws its sampler's seed from the child (``random_raw``), the warm fit the first draw, the cold
  fit the next.

A spawned Generator costs 20-45 us to build, more than the tracked fit it seeds; the draws of
the children are computed in one compiled call instead (numpy's SeedSequence and PCG64,
``_seed_kernels``), and a Generator is built only for the profiles that need one (fits on the
numpy path, model selection).
"""
from __future__ import annotations

import numpy as np

from deburr_lab import _seed_kernels as K

__all__ = ["Seeds", "profile_seeds", "raw_draws"]

_U32 = 0xFFFFFFFF


def raw_draws(seed, n):
    """``np.random.default_rng(seed).bit_generator.random_raw(n)`` for an int ``0 <= seed <
    2**64``, without building the Generator (~8 us, as much as a whole corner fit).

    >>> bool((raw_draws(7, 3) == np.random.default_rng(7).bit_generator.random_raw(3)).all())
    True
    """
    seed = int(seed)
    out = np.empty(int(n), np.uint64)
    K.pcg64_draws(seed & 0xFFFFFFFF, seed >> 32, 1 if seed < 2**32 else 2, out)
    return out


def profile_seeds(rng, n):
    """``(n,)`` int64 seeds of a scan's profiles: ``np.random.default_rng(rng).integers(0, 2**32,
    size=n)`` (one draw for the whole scan; a Generator per profile costs ~26 us)."""
    return np.random.default_rng(rng).integers(0, 2**32, size=int(n))


def _words(value):
    """numpy's ``_coerce_to_uint32_array`` of an int or a sequence of ints (None otherwise)."""
    if isinstance(value, (int, np.integer)) and not isinstance(value, bool):
        v = int(value)
        if v < 0:
            return None
        out = []
        while True:
            out.append(v & _U32)
            v >>= 32
            if not v:
                return out
    if isinstance(value, (list, tuple, np.ndarray)):
        out = []
        for item in value:
            w = _words(item)
            if w is None:
                return None
            out += w
        return out
    return None


def _two_draws(rng):
    """(warm, cold) sampler seeds of one rng: an int twice, a Generator's next two draws."""
    if isinstance(rng, (int, np.integer)) and not isinstance(rng, bool):
        return (int(rng) % 2**32, int(rng) % 2**32)
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    return tuple(int(v) & _U32 for v in gen.bit_generator.random_raw(2))


class Seeds:
    """The seeds of a batch's profiles (see the module docstring).

    Make them with :meth:`ints`, :meth:`spawned` or :meth:`given`; :meth:`rng` is what a
    Python-level fit takes as its ``rng``, :meth:`kernel_pairs` the (warm, cold) 32-bit seeds of
    ``deburr_lab.fit.track``.
    """

    def __init__(self, n, ints=None, entropy=None, keys=None, objects=None):
        self.n = int(n)
        self._ints = ints
        self._entropy = entropy
        self._keys = keys
        self._objects = objects
        self._built = {}

    def __len__(self):
        return self.n

    @classmethod
    def ints(cls, values):
        """Profile ``i`` seeded with the int ``values[i]``."""
        values = np.asarray(values, dtype=np.int64).ravel()
        return cls(values.size, ints=values)

    @classmethod
    def given(cls, rngs):
        """Profile ``i`` fitted with ``rngs[i]`` as it is (an int, a Generator or None)."""
        return cls(len(rngs), objects=list(rngs))

    @classmethod
    def spawned(cls, rng, n):
        """Profile ``i`` seeded with child ``i`` of ``np.random.default_rng(rng).spawn(n)``.

        A Generator ``rng`` is spawned from for real (its count of spawned children moves on,
        as ``Generator.spawn`` does); an int, a sequence of ints or None is not built at all.
        """
        n = int(n)
        if isinstance(rng, np.random.Generator) or not (rng is None or _words(rng) is not None):
            return cls(n, objects=np.random.default_rng(rng).spawn(n))
        seq = np.random.SeedSequence(rng)
        first = int(seq.n_children_spawned)
        keys = np.empty((n, len(seq.spawn_key) + 1), dtype=np.uint64)
        keys[:, :-1] = np.asarray(seq.spawn_key, dtype=np.uint64)
        keys[:, -1] = np.arange(first, first + n, dtype=np.uint64)
        return cls(n, entropy=seq.entropy, keys=keys)

    def rng(self, i):
        """The ``rng`` of profile ``i`` for a Python-level fit: its int, or its Generator (built
        once: a caller that draws from it, such as model selection, leaves the fit the rest)."""
        if self._ints is not None:
            return int(self._ints[i])
        if self._objects is not None:
            return self._objects[i]
        gen = self._built.get(i)
        if gen is None:
            seq = np.random.SeedSequence(self._entropy,
                                         spawn_key=tuple(int(k) for k in self._keys[i]))
            gen = self._built[i] = np.random.Generator(np.random.PCG64(seq))
        return gen

    def split(self, n):
        """The seeds of ``n`` sub-batches of the same profiles (a plan's regions): sub-batch
        ``k`` seeds profile ``i`` with ``default_rng(rng(i)).spawn(n)[k]``."""
        if self._keys is not None:
            out = []
            for k in range(int(n)):
                keys = np.empty((self.n, self._keys.shape[1] + 1), dtype=np.uint64)
                keys[:, :-1] = self._keys
                keys[:, -1] = k
                out.append(Seeds(self.n, entropy=self._entropy, keys=keys))
            return out
        # (one spawn of n per profile: spawning moves a Generator's count of children on)
        spawned = [np.random.default_rng(self.rng(i)).spawn(int(n)) for i in range(self.n)]
        return [Seeds(self.n, objects=[row[k] for row in spawned]) for k in range(int(n))]

    def kernel_pairs(self, index):
        """``(K, 2)`` int64 (warm, cold) sampler seeds of the profiles ``index``: an int seeds
        both fits; a child's next two draws (the warm fit's, then the cold fit's)."""
        index = np.asarray(index, dtype=np.int64).ravel()
        if self._ints is not None:
            s = self._ints[index] % 2**32
            return np.ascontiguousarray(np.column_stack((s, s)))
        if self._objects is not None:
            return np.array([_two_draws(self._objects[i]) for i in index.tolist()],
                            dtype=np.int64).reshape(-1, 2)
        raw = np.empty((index.size, 2), dtype=np.uint64)
        if index.size:
            run = _words(self._entropy)
            run = run + [0] * max(0, K.POOL_SIZE - len(run))
            K.spawn_draws(np.array(run, dtype=np.uint64),
                          np.ascontiguousarray(self._keys[index]), raw)
            for j, i in enumerate(index.tolist()):
                if i in self._built:
                    raw[j] = self._built[i].bit_generator.random_raw(2)
        return (raw & np.uint64(_U32)).astype(np.int64)
