"""The cutter path of one profile (:class:`ToolPath`) and its clearance tolerance."""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ['ToolPath', 'TOL', 'DEFAULT_RADIUS', 'DEFAULT_STEP', 'DEFAULT_LEAD', 'MODES']


# The cutter: the paper's verification used a 6 mm four-edge end mill (Sec. 3), radius 3 mm; poses
# every 0.1 mm of contour, from 1 mm before a burr to 1 mm after it (lead-in and lead-out).
DEFAULT_RADIUS = 3.0
DEFAULT_STEP = 0.1
DEFAULT_LEAD = 1.0
# Cutter placements (Fig. 7): the flank on the contour (axis along the path) or the end (axis
# along the normal).
MODES = ("flank", "end")

# Clearance tolerance, mm: 1 um, the acceptance criterion of the cutter placement; far above the
# ~1e-12 mm round-off of the offsets and above the model projections' convergence tolerance.
TOL = 1e-6

@dataclass(frozen=True)
class ToolPath:
    """Cutter path of one profile.

    Attributes
    ----------
    points : (K, 4) float
        ``[x, z, nx, nz]`` per pose: the cutter centre (``flank``) or tool centre point on the
        contour (``end``), and the unit tool axis / contact normal (towards the sensor).
    feet : (K, 2) float
        Foot points on the nominal contour (the contact points).
    centres : (K, 2) float
        ``feet + radius * normal`` (the cutter centre in flank mode; the centre of the cutter's
        rounded envelope in end mode), used by :func:`gouge_check`.
    mode : str
    radius : float
    step : float
    clipped : int
        Candidate poses removed because they would gouge the contour.
    x_extent : (2,) tuple or None
        x range of the visible contour the path was built on (the nominal for gouge checks).
    """

    points: np.ndarray
    feet: np.ndarray
    centres: np.ndarray
    mode: str
    radius: float
    step: float
    clipped: int = 0
    x_extent: tuple | None = None

    def __len__(self):
        return int(self.points.shape[0])

    @classmethod
    def empty(cls, mode, radius, step):
        """The path of a profile with nothing to cut: no poses."""
        none = np.empty((0, 2))
        return cls(np.empty((0, 4)), none, none, mode, float(radius), float(step), 0, None)

    def __array__(self, dtype=None, copy=None):
        """``np.asarray(path)`` is the ``(K, 4)`` ``[x, z, nx, nz]`` array of docs/design.md."""
        return np.asarray(self.points, dtype=dtype)

    def __repr__(self):
        return (f"ToolPath(mode={self.mode!r}, poses={len(self)}, radius={self.radius:g}, "
                f"step={self.step:g}, clipped={self.clipped})")

    def to_list(self, ndigits=6):
        """``[[x, z, nx, nz], ...]`` rounded to ``ndigits`` (JSON)."""
        return [[round(float(v), ndigits) for v in row] for row in self.points]

    def to_dict(self):
        return {"mode": self.mode, "radius": float(self.radius), "step": float(self.step),
                "clipped": int(self.clipped), "points": self.to_list()}

    def to_csv(self, path):
        """Write ``x,z,nx,nz`` (mm, unit axis) with a header, 6 decimals; returns the path."""
        path = Path(path)
        lines = ["x,z,nx,nz"] + [",".join(f"{v:.6f}" for v in row) for row in self.points]
        path.write_text("\n".join(lines) + "\n")
        return path
