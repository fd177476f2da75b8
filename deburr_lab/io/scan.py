"""The data model of profiles and scans: :class:`Profile` and :class:`Scan`.

Data model (docs/design.md): a :class:`Profile` is one laser line ``x (M,)``, ``z (M,)`` with
``valid (M,)``; a :class:`Scan` is ``N`` profiles stacked into ``(N, M)`` arrays, padded with
invalid NaN rows after ``counts[i]`` real rows.

Conventions shared by every reader:

- Readers only open their input for reading; arrays come back as read-only copies.
- A dropout (empty or NaN z in CSV, NaN in NPZ, pixel value 0 in SICK JSON) is ``valid = False``
  with ``z = NaN``. A profile whose points are all dropouts is a valid profile with no data; a
  file with fewer than 2 valid points in total is a :class:`~deburr_lab.errors.DataError`.
- Unit guard (CSV, NPZ, point clouds): x spanning < 0.5 with ``|x| < 1`` looks like metres,
  a span > 5000 like micrometres; both raise DataError with a hint unless ``units=`` is given
  (``"mm"`` keeps the numbers, ``"m"`` and ``"um"`` convert x, z and y to mm).
- Every problem is a DataError naming the file (and, for CSV, the line and column).
- Writers take ``(data, path)`` (``(path, data)`` is accepted too) and return the path.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from deburr_lab.errors import DataError

__all__ = ['Profile', 'Scan']


def frozen_array(values, dtype, ndim=None, name="array"):
    arr = np.array(values, dtype=dtype, copy=True)
    if ndim is not None and arr.ndim != ndim:
        raise DataError(None, f"{name} must be {ndim}-D, got shape {arr.shape}")
    arr.flags.writeable = False
    return arr

def owned_array(values, dtype, ndim=None, name="array"):
    """:func:`frozen_array` for an array the caller hands over: no copy when it is already a
    writable array of that dtype that owns its memory (or views a buffer nobody else sees)."""
    if not (isinstance(values, np.ndarray) and values.dtype == dtype and values.flags.writeable):
        return frozen_array(values, dtype, ndim, name)
    if ndim is not None and values.ndim != ndim:
        raise DataError(None, f"{name} must be {ndim}-D, got shape {values.shape}")
    values.flags.writeable = False
    return values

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
        x = frozen_array(self.x, np.float64, 1, "x")
        z = frozen_array(self.z, np.float64, 1, "z")
        valid = frozen_array(self.valid, bool, 1, "valid")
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
        self._setup(frozen_array)

    @classmethod
    def _owned(cls, x, z, valid, y=None, ids=None, counts=None, source=None, meta=None):
        """A Scan that takes ownership of ``x``, ``z`` (float64 (N, M)) and ``valid`` (bool
        (N, M)) instead of copying them (the caller keeps no other reference): the checks of the
        constructor, the arrays made read-only in place. For readers whose arrays are fresh."""
        self = cls.__new__(cls)
        for name, value in (("x", x), ("z", z), ("valid", valid), ("y", y), ("ids", ids),
                            ("counts", counts), ("source", source),
                            ("meta", {} if meta is None else meta)):
            object.__setattr__(self, name, value)
        self._setup(owned_array)
        return self

    def _setup(self, frozen):
        z = frozen(self.z, np.float64, 2, "z")
        n, m = z.shape
        x = self.x
        if np.ndim(x) == 1:
            x = np.broadcast_to(np.asarray(x, dtype=np.float64), (n, m))
            x = frozen_array(x, np.float64, 2, "x")
        else:
            x = frozen(x, np.float64, 2, "x")
        valid = frozen(self.valid, bool, 2, "valid")
        if not (x.shape == z.shape == valid.shape):
            raise DataError(self.source, f"x, z, valid shapes differ: {x.shape}, {z.shape}, "
                                         f"{valid.shape}")
        y = np.full(n, np.nan) if self.y is None else self.y
        ids = np.arange(n) if self.ids is None else self.ids
        counts = np.full(n, m) if self.counts is None else self.counts
        y = frozen_array(y, np.float64, 1, "y")
        ids = frozen_array(ids, np.int64, 1, "ids")
        counts = frozen_array(counts, np.int64, 1, "counts")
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

    @classmethod
    def from_profiles(cls, profiles, y=None, meta=None):
        """Stack profiles into one scan, padded with invalid NaN rows.

        Parameters
        ----------
        profiles : sequence of objects with ``x``, ``z``, ``valid`` (M_i,) arrays
            :class:`Profile`, :class:`deburr_lab.sim.synthetic.SyntheticProfile`, ...
        y : (N,) array_like, optional
            Position of each profile along the scan, mm; default ``0, 1, 2, ...``.
        meta : dict, optional

        Returns
        -------
        Scan
        """
        profiles = list(profiles)
        if not profiles:
            raise DataError(None, "a scan needs at least one profile")
        n = len(profiles)
        counts = np.array([np.size(p.x) for p in profiles], dtype=np.int64)
        m = int(counts.max())
        xs, zs = np.full((n, m), np.nan), np.full((n, m), np.nan)
        valid = np.zeros((n, m), bool)
        for i, p in enumerate(profiles):
            k = counts[i]
            xs[i, :k], zs[i, :k], valid[i, :k] = p.x, p.z, p.valid
        y = np.arange(n, dtype=float) if y is None else np.asarray(y, dtype=float)
        return cls(x=xs, z=zs, valid=valid, y=y, ids=np.arange(n), counts=counts, source=None,
                   meta={"units": "mm", **(meta or {})})

    def every(self, stride):
        """Every ``stride``-th profile, starting with the first (a preview of a long scan)."""
        if stride == 1:
            return self
        sel = np.arange(0, len(self), stride)
        return type(self)(x=self.x[sel], z=self.z[sel], valid=self.valid[sel], y=self.y[sel],
                          ids=self.ids[sel], counts=self.counts[sel], source=self.source,
                          meta=dict(self.meta))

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
