"""Readers and writers for profiles and scans; everything comes back in mm with a validity mask.

Data model (docs/design.md): a :class:`Profile` is one laser line ``x (M,)``, ``z (M,)`` with
``valid (M,)``; a :class:`Scan` is ``N`` profiles stacked into ``(N, M)`` arrays, padded with
invalid NaN rows after ``counts[i]`` real rows. Readers never write to their input.
"""
from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["Profile", "Scan"]


def _frozen_array(values, dtype, ndim=None, name="array"):
    arr = np.array(values, dtype=dtype, copy=True)
    if ndim is not None and arr.ndim != ndim:
        raise DataError(None, f"{name} must be {ndim}-D, got shape {arr.shape}")
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, repr=False)
class Profile:
    """One laser-line profile.

    Attributes
    ----------
    x : (M,) float64
        Position across the laser line, mm.
    z : (M,) float64
        Height (towards the sensor), mm; NaN at dropouts.
    valid : (M,) bool
        True where the sensor returned a point.
    y : float
        Position along the scan, mm (NaN if unknown).
    id : int
        Profile number in its scan (or file).
    source : str or None
        File it was read from.
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    y: float = float("nan")
    id: int = 0
    source: str | None = None

    def __post_init__(self):
        x = _frozen_array(self.x, np.float64, 1, "x")
        z = _frozen_array(self.z, np.float64, 1, "z")
        valid = _frozen_array(self.valid, bool, 1, "valid")
        if not (x.shape == z.shape == valid.shape):
            raise DataError(self.source, f"x, z, valid shapes differ: {x.shape}, {z.shape}, "
                                         f"{valid.shape}")
        object.__setattr__(self, "x", x)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "valid", valid)
        object.__setattr__(self, "y", float(self.y))
        object.__setattr__(self, "id", int(self.id))

    @property
    def points(self):
        """(K, 2) float64 ``(x, z)`` of the valid points."""
        return np.column_stack((self.x[self.valid], self.z[self.valid]))

    @property
    def n_points(self):
        return int(self.x.size)

    @property
    def n_valid(self):
        return int(np.count_nonzero(self.valid))

    def __repr__(self):
        return (f"Profile(id={self.id}, y={self.y:g}, n_points={self.n_points}, "
                f"n_valid={self.n_valid}, source={self.source!r})")


@dataclass(frozen=True, repr=False)
class Scan:
    """Profiles stacked row by row.

    Attributes
    ----------
    x, z : (N, M) float64
        mm; z is NaN at dropouts and padding.
    valid : (N, M) bool
    y : (N,) float64
        Position of each profile along the scan, mm.
    ids : (N,) int64
    counts : (N,) int64
        Real rows per profile; columns ``counts[i]:`` are padding (invalid).
    source : str or None
    meta : dict
        Reader name, units, pixel sizes, origin, ...
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    y: np.ndarray = None
    ids: np.ndarray = None
    counts: np.ndarray = None
    source: str | None = None
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        z = _frozen_array(self.z, np.float64, 2, "z")
        n, m = z.shape
        x = np.array(self.x, dtype=np.float64)
        if x.ndim == 1:
            x = np.broadcast_to(x, (n, m))
        x = _frozen_array(x, np.float64, 2, "x")
        valid = _frozen_array(self.valid, bool, 2, "valid")
        if not (x.shape == z.shape == valid.shape):
            raise DataError(self.source, f"x, z, valid shapes differ: {x.shape}, {z.shape}, "
                                         f"{valid.shape}")
        y = np.full(n, np.nan) if self.y is None else self.y
        ids = np.arange(n) if self.ids is None else self.ids
        counts = np.full(n, m) if self.counts is None else self.counts
        y = _frozen_array(y, np.float64, 1, "y")
        ids = _frozen_array(ids, np.int64, 1, "ids")
        counts = _frozen_array(counts, np.int64, 1, "counts")
        for name, arr in (("y", y), ("ids", ids), ("counts", counts)):
            if arr.shape != (n,):
                raise DataError(self.source, f"{name} has shape {arr.shape}, expected ({n},)")
        if np.any(counts < 0) or np.any(counts > m):
            raise DataError(self.source, f"counts must lie in [0, {m}]")
        for name, value in (("x", x), ("z", z), ("valid", valid), ("y", y), ("ids", ids),
                            ("counts", counts)):
            object.__setattr__(self, name, value)
        object.__setattr__(self, "meta", dict(self.meta))

    def __len__(self):
        return int(self.z.shape[0])

    def profile(self, i):
        """Profile ``i`` (negative counts from the end): its first ``counts[i]`` rows only."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"profile index {i} out of range for a scan of {n} profiles")
        i = int(i) % n
        k = int(self.counts[i])
        return Profile(self.x[i, :k], self.z[i, :k], self.valid[i, :k], y=self.y[i],
                       id=self.ids[i], source=self.source)

    def __iter__(self):
        for i in range(len(self)):
            yield self.profile(i)

    @property
    def n_valid(self):
        return int(np.count_nonzero(self.valid))

    def __repr__(self):
        n, m = self.z.shape
        return (f"Scan(n_profiles={n}, max_points={m}, n_valid={self.n_valid}, "
                f"reader={self.meta.get('reader')!r}, source={self.source!r})")
