"""What the engine returns per profile (:class:`ProfileResult`, or :class:`ProfileFailure` with the
reason) and the command line's per-profile JSON (:data:`JSON_KEYS`, deterministic rounding).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ['ProfileResult', 'ProfileFailure', 'JSON_KEYS']


#: Keys of the per-profile JSON, in output order (the command line's contract).
JSON_KEYS = ("model", "params", "r2", "eps_mm", "n_points", "n_valid", "iterations", "inlier",
             "burr", "distance_mm", "burrs", "corner", "toolpath", "burr_present", "pvalue")

# Output rounding: coordinates and distances to 1 nm (6 decimals of mm) - far below any sensor's
# noise, and it makes the JSON byte-stable across platforms; parameters keep 12 significant digits
# (polynomial coefficients of high order are tiny); p-values keep 6 significant digits.
MM_DIGITS = 6

def round_mm(v):
    v = float(v)
    return round(v, MM_DIGITS) if math.isfinite(v) else None

def round_sig(v, digits):
    v = float(v)
    return float(f"{v:.{digits}g}") if math.isfinite(v) else None

@dataclass(frozen=True, repr=False)
class ProfileResult:
    """Everything the pipeline found on one profile.

    Attributes
    ----------
    model_name : str
        The family used (the selected one for ``model="auto"``).
    model : CurveModel
        The fitted nominal boundary.
    fit : RansacResult or CornerResult
        The robust fit (``iterations``, ``threshold``...). ``model`` may differ from ``fit.model``
        for the numpy-path families: the pipeline polishes it by least squares on the consensus
        set (kept only when the MSAC cost drops).
    inlier : (M,) bool
        Points within the fit's threshold of ``model``, per input row (False at dropouts).
    r2 : float
        Coefficient of determination of the fit on its inliers.
    burrs : BurrResult
    toolpath : ToolPath
    corner : (2,) tuple or None
        Vertex of the corner model.
    n_points, n_valid : int
    sensor : (2,) tuple
    requested : str
        The model asked for (``"auto"`` or the family).
    selection : object or None
        The selector's result for ``model="auto"``.
    profile_id : int or None
    source : str or None
    """

    model_name: str
    model: object
    fit: object
    inlier: np.ndarray
    r2: float
    burrs: object
    toolpath: object
    corner: tuple | None
    n_points: int
    n_valid: int
    sensor: tuple
    requested: str
    selection: object = field(default=None)
    profile_id: int | None = None
    source: str | None = None

    @property
    def iterations(self):
        return int(getattr(self.fit, "iterations", 0))

    @property
    def burr_present(self):
        return bool(self.burrs.test.burr_present)

    def __repr__(self):
        return (f"ProfileResult(model={self.model_name!r}, n_valid={self.n_valid}/{self.n_points}, "
                f"r2={self.r2:.6f}, eps={self.burrs.eps:.4g}, burrs={len(self.burrs.segments)}, "
                f"burr_present={self.burr_present}, pvalue={self.burrs.test.pvalue:.3g}, "
                f"poses={len(self.toolpath)})")

    def to_json_dict(self):
        """The command line's per-profile JSON object (keys :data:`JSON_KEYS`, deterministic floats)."""
        b = self.burrs
        return {
            "model": self.model_name,
            "params": {k: round_sig(v, 12) for k, v in self.model.params.items()},
            "r2": round_mm(self.r2),
            "eps_mm": round_mm(b.eps),
            "n_points": int(self.n_points),
            "n_valid": int(self.n_valid),
            "iterations": self.iterations,
            "inlier": self.inlier.astype(int).tolist(),
            "burr": b.mask.astype(int).tolist(),
            "distance_mm": [round_mm(v) for v in b.distance],
            "burrs": [{k: round_mm(v) for k, v in s.to_dict().items()} for s in b.segments],
            "corner": None if self.corner is None else [round_mm(v) for v in self.corner],
            "toolpath": self.toolpath.to_list(MM_DIGITS),
            "burr_present": bool(b.test.burr_present),
            "pvalue": round_sig(b.test.pvalue, 6),
        }

    to_dict = to_json_dict

@dataclass(frozen=True)
class ProfileFailure:
    """A profile of a scan that could not be processed (too few points, failed fit...)."""

    message: str
    n_points: int
    n_valid: int
    profile_id: int | None = None
    requested: str | None = None

    burr_present = False

    def to_json_dict(self):
        """Same keys as :meth:`ProfileResult.to_json_dict` (empty/null values) plus ``error``."""
        m = int(self.n_points)
        return {"model": None, "params": {}, "r2": None, "eps_mm": None, "n_points": m,
                "n_valid": int(self.n_valid), "iterations": 0, "inlier": [0] * m, "burr": [0] * m,
                "distance_mm": [None] * m, "burrs": [], "corner": None, "toolpath": [],
                "burr_present": False, "pvalue": None, "error": self.message}

    to_dict = to_json_dict
