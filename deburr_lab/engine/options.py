"""The engine's settings of one run (epsilon, sensor, RANSAC threshold, cutter), checked in one
place, and the model name a user asked for."""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deburr_lab.burrs import check_eps
from deburr_lab.errors import DataError
from deburr_lab.models import MODEL_CHOICES
from deburr_lab.toolpath.path import DEFAULT_LEAD, DEFAULT_RADIUS, DEFAULT_STEP, MODES

__all__ = ["Options", "check_model_name", "MODEL_NAMES"]

#: Model names the engine accepts: every family of the registry, and ``"auto"``.
MODEL_NAMES = MODEL_CHOICES


def check_model_name(model, source=None):
    """Lower-cased model name, or DataError naming the known ones."""
    name = str(getattr(model, "name", model)).lower()
    if name not in MODEL_NAMES:
        raise DataError(source, f"unknown model {model!r}; choose from {', '.join(MODEL_NAMES)}")
    return name


@dataclass(frozen=True)
class Options:
    """What every profile of a run shares.

    Attributes
    ----------
    eps : float or "auto"
        Allowable boundary error, mm (:func:`deburr_lab.burrs.find_burrs`).
    sensor : (2,) tuple or None
        Sensor position ``(x, z)``; None: above each profile (:func:`burrs.default_sensor`).
    threshold : float or None
        RANSAC inlier distance, mm; None: automatic (:func:`deburr_lab.fit.ransac`).
    probability : float
        RANSAC success probability.
    tool_radius, step, lead : float
        Cutter radius, pose spacing and lead-in/out, mm (:func:`deburr_lab.toolpath.cutter_path`).
    mode : {"flank", "end"}
    whole : bool
        Place the cutter over the whole visible contour, not only over the burrs.
    levels : bool
        A second level above the fitted face fails the profile ("model does not fit",
        :func:`deburr_lab.burrs.second_levels`) instead of reading as a burr over a large share of
        it. For a free fit (``profile``, ``scan --model``); False where the model comes from the
        CAD or a plan region: the nominal says the face is one level, so a plateau on it is
        material to remove (a gate stub, a riser).
    """

    eps: object = "auto"
    sensor: tuple | None = None
    threshold: float | None = None
    probability: float = 0.99
    tool_radius: float = DEFAULT_RADIUS
    step: float = DEFAULT_STEP
    lead: float = DEFAULT_LEAD
    mode: str = "flank"
    whole: bool = False
    levels: bool = True

    def __post_init__(self):
        check_eps(self.eps)
        tr = self.tool_radius
        if isinstance(tr, bool) or not (isinstance(tr, (int, float, np.floating,
                                                        np.integer)) and tr > 0):
            raise DataError(None, f"tool radius must be > 0 mm, got {tr!r}")
        if self.sensor is not None:
            try:
                sensor = tuple(float(v) for v in np.ravel(self.sensor))
            except (TypeError, ValueError):
                raise DataError(None, f"sensor must be two numbers (x, z), got {self.sensor!r}") \
                    from None
            if len(sensor) != 2:
                raise DataError(None, f"sensor must be two numbers (x, z), got {sensor}")
            object.__setattr__(self, "sensor", sensor)
        if self.threshold is not None:
            try:
                t = float(self.threshold)
            except (TypeError, ValueError):
                raise DataError(None, f"threshold must be > 0 mm, got {self.threshold!r}") \
                    from None
            if not (math.isfinite(t) and t > 0.0):
                raise DataError(None, f"threshold must be > 0 mm, got {self.threshold!r}")
        p = self.probability
        if isinstance(p, bool) or not (0.0 < float(p) < 1.0):
            raise DataError(None, f"probability must lie in (0, 1), got {p!r}")
        if self.mode not in MODES:
            raise ValueError(f"mode must be 'flank' or 'end', got {self.mode!r}")
        if not (self.step > 0 and self.lead >= 0):
            raise ValueError(f"need radius > 0, step > 0, lead >= 0 (got {tr}, {self.step}, "
                             f"{self.lead})")

    @property
    def eps_value(self):
        """Epsilon as a float, NaN for ``"auto"``."""
        return check_eps(self.eps)

    @classmethod
    def take(cls, kwargs):
        """Options from keyword arguments (removed from ``kwargs``); the rest stays."""
        fields = cls.__dataclass_fields__
        return cls(**{k: kwargs.pop(k) for k in list(kwargs) if k in fields})
