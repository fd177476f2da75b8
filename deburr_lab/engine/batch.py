"""What the engine works on: a batch of profiles - a scan's ``(N, M)`` rows, a plan region's rows of
every profile, one profile (N = 1) - with each profile's valid points gathered in one compiled
pass."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import deburr_lab.engine._kernels as K
from deburr_lab.errors import DataError

__all__ = ["Batch"]


@dataclass(frozen=True, repr=False)
class Batch:
    """Profiles processed together.

    Attributes
    ----------
    x, z : (N, M) float
        The rows (z NaN at dropouts and padding).
    valid : (N, M) bool
        Rows with a measurement that belong to the batch (a plan region's rows only).
    counts : (N,) int
        Rows per profile (padding after).
    ids : (N,) int
        Profile ids.
    source : str or None
    region : (N, M) bool or None
        The rows that belong to each profile (a plan region: its x range); None: all rows.
    points : (N, M, 2) float
        Each profile's valid points in ``[:n_valid[i]]``, in row order.
    rows : (N, M) int
        Their row numbers.
    n_valid : (N,) int
    n_points : (N,) int
        Rows per profile, dropouts included (of its region, for a region).
    default_sensor : (N, 2) float
        :func:`deburr_lab.burrs.default_sensor` of each profile's points (NaN without points).
    """

    x: np.ndarray
    z: np.ndarray
    valid: np.ndarray
    counts: np.ndarray
    ids: np.ndarray
    source: str | None
    region: np.ndarray | None
    points: np.ndarray = field(default=None)
    rows: np.ndarray = field(default=None)
    n_valid: np.ndarray = field(default=None)
    n_points: np.ndarray = field(default=None)
    default_sensor: np.ndarray = field(default=None)

    def __len__(self):
        return int(self.counts.shape[0])

    @property
    def width(self):
        return int(self.x.shape[1])

    @classmethod
    def from_arrays(cls, x, z, valid=None, counts=None, ids=None, source=None, region=None):
        """A batch of ``(N, M)`` (or ``(M,)``: one profile) rows; ``region`` keeps only those
        rows of each profile."""
        x = np.atleast_2d(np.asarray(x, dtype=np.float64))
        z = np.atleast_2d(np.asarray(z, dtype=np.float64))
        if x.shape != z.shape:
            raise DataError(source, f"x and z differ in length ({x.shape[-1]} and "
                                    f"{z.shape[-1]})" if x.shape[0] == z.shape[0] == 1 else
                            f"x and z must have the same (N, M) shape, got {x.shape}, {z.shape}")
        n, m = x.shape
        if valid is None:
            valid = np.ones((n, m), dtype=bool)
        else:
            valid = np.atleast_2d(np.asarray(valid, dtype=bool))
            if valid.shape != x.shape:
                raise DataError(source, f"valid has {valid.shape[-1]} rows, x has {m}"
                                if n == 1 else f"valid must be (N, M) = {x.shape}, got "
                                               f"{valid.shape}")
        counts = np.full(n, m, dtype=np.int64) if counts is None else \
            np.asarray(counts, dtype=np.int64).ravel()
        ids = np.arange(n, dtype=np.int64) if ids is None else np.asarray(ids, dtype=np.int64)
        inside = np.arange(m)[None, :] < counts[:, None]
        if region is not None:
            region = np.atleast_2d(np.asarray(region, dtype=bool)) & inside
            n_points = region.sum(axis=1).astype(np.int64)
            use = valid & region
        else:
            n_points = counts.copy()
            use = valid
        gathered = K.Gathered(np.empty((n, m, 2)), np.empty((n, m), dtype=np.int64),
                              np.zeros(n, dtype=np.int64), np.empty((n, 2)))
        K.gather_all(np.ascontiguousarray(x), np.ascontiguousarray(z),
                     np.ascontiguousarray(use), counts, gathered)
        return cls(x=x, z=z, valid=use, counts=counts, ids=ids, source=source, region=region,
                   points=gathered.P, rows=gathered.rows, n_valid=gathered.nv,
                   n_points=n_points, default_sensor=gathered.sensor)

    @classmethod
    def from_scan(cls, scan, region=None, source=None):
        """A batch of a :class:`deburr_lab.io.Scan`'s profiles."""
        return cls.from_arrays(scan.x, scan.z, scan.valid, scan.counts, scan.ids,
                               source if source is not None else scan.source, region)

    def nearest(self, target):
        """(N,) int: each profile's valid point whose x is nearest ``target`` (N,) (the first
        of equal ones)."""
        out = np.zeros(len(self), dtype=np.int64)
        K.nearest_points(self.points, self.n_valid, np.ascontiguousarray(target, dtype=float),
                         out)
        return out

    def points_of(self, i):
        """(n_valid, 2) view: profile ``i``'s valid points."""
        return self.points[i, : self.n_valid[i]]

    def rows_of(self, i):
        """(n_points,) int: the rows of profile ``i`` (its region's, for a region)."""
        if self.region is None:
            return np.arange(int(self.counts[i]))
        return np.flatnonzero(self.region[i])

    def local_rows(self, i):
        """(n_valid,) int: each valid point's index among :meth:`rows_of` (its input row when
        the batch has no region)."""
        rows = self.rows[i, : self.n_valid[i]]
        if self.region is None:
            return rows
        return np.searchsorted(self.rows_of(i), rows)
