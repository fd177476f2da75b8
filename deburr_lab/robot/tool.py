"""The cutter: one home for the tool geometry and the two placements of the paper's Fig. 7.

The tool is a flat end mill (a cylinder of radius ``radius`` with its flat end face, the flutes
``flute_length`` long), a plain shank of radius ``shank_radius`` above the flutes up to
``stick_out`` mm from the tip, then the holder (collet nut) of radius ``holder_radius`` and
length ``holder_length``. Every direction is the **tool axis**: a unit vector from the tool tip
into the spindle. The tool centre point (TCP) is the centre of the end face.

Placements (``placement``), for a contact point ``p`` on the nominal surface with unit normal
``n`` (towards the outside / the sensor) and unit direction ``t`` of the edge or section path
(tangent to the surface; ``BurrSpan.direction``):

- ``"flank"`` (the default; Fig. 7b, the paper's step 3(2)): "the cutter axis is placed
  parallel to the direction of the contour, the centre of the cutter is shifted in the direction
  of n1 according to the cutter radius". The contour runs along the path, so the axis is
  ``side * t`` - it leaves the section plane, and the section plane cuts the cutter in a circle
  of radius ``radius`` centred at ``p + radius * n``, which is the paper's 2D picture (and
  :func:`deburr_lab.sweep.sweep`'s ``mode="flank"``, whose axis is the path tangent: the two
  agree). The TCP is ``p + radius * n - flank_shift * axis``: the contact's section meets the
  flutes ``flank_shift`` mm up from the tip, not at the tip's corner. The flank touches the
  nominal along a line through ``p`` in the direction of travel. The shank and the holder then
  stand behind the cutter *along* the path, ``radius`` above the surface: where the surface goes
  on along the path (a plate, a long straight edge), the 11 mm holder dips into it, and the
  collision check says so (see docs/robot.md, "Placements").
- ``"across"`` (the in-plane variant): the axis ``side * (n x t)`` lies in the section plane,
  across the travel, in the tangent plane; same TCP rule. The flank shaves the burr sideways as
  a side-milling cutter does, and the spindle stands off across the section - where a casting's
  surface falls away (a parting line on a rounded section) or beside a plate's edge, it is the
  one that keeps the holder clear.
- ``"end"`` (Fig. 7a, step 3(1)): "the bottom of the cutter is aligned with the contour curve,
  with the cutter's axis and the curve normal facing the same direction": axis ``n``, TCP ``p``;
  the end face sweeps a band ``2 * radius`` wide (face milling; the bow-shaped loops over gates).

Examples
--------
>>> import numpy as np
>>> tool = Cutter()
>>> tcp, axis = tool.place([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]], [[1.0, 0.0, 0.0]])
>>> tcp.round(3).tolist(), axis.round(3).tolist()
([[-3.0, 0.0, 3.0]], [[1.0, 0.0, 0.0]])
>>> tcp, axis = Cutter(placement="across").place([[0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]],
...                                              [[1.0, 0.0, 0.0]])
>>> tcp.round(3).tolist(), axis.round(3).tolist()
([[0.0, -3.0, 3.0]], [[0.0, 1.0, 0.0]])
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

import numpy as np

from deburr_lab.errors import DataError

__all__ = ["Cutter", "PLACEMENTS", "unit_rows", "tangent_travel", "positive", "slerp_rows"]

#: Placements: the paper's Fig. 7b (axis along the path), its in-plane variant, Fig. 7a.
PLACEMENTS = ("flank", "across", "end")

# Norms below this are "no direction" (a travel direction along the normal, a zero step).
_EPS_DIRECTION = 1e-9


@dataclass(frozen=True)
class Cutter:
    """Geometry of the end mill, its shank and holder, and how it is placed on a contact.

    Parameters
    ----------
    radius : float
        Cutter radius, mm. 3 mm: the paper's 6 mm four-flute end mill (Sec. 3).
    flute_length : float
        Cutting length from the tip, mm. 13 mm: the flute length of a 6 mm DIN 6527 K (short)
        end mill.
    shank_radius : float
        Radius of the plain shank above the flutes, mm (the 6 mm shank of the same mill).
    stick_out : float
        Tip to holder face, mm (the length the shank sticks out of the collet).
    holder_radius, holder_length : float
        The holder (collet nut) as a cylinder, mm: 11 x 30 mm is an ER16 mini nut (22 mm across).
    placement : {"flank", "across", "end"}
        See the module docstring.
    flank_shift : float
        Flank and across placements: the contact sits this far up the flutes from the tip, mm.
    side : {+1, -1}
        Flank: which way along the path the spindle stands (axis ``side * t``); across: which
        way across the section (axis ``side * n x t``).
    """

    radius: float = 3.0
    flute_length: float = 13.0
    shank_radius: float = 3.0
    stick_out: float = 30.0
    holder_radius: float = 11.0
    holder_length: float = 30.0
    placement: str = "flank"
    flank_shift: float = 3.0
    side: int = 1

    def __post_init__(self):
        if self.placement not in PLACEMENTS:
            raise DataError(None, f"placement must be one of {', '.join(PLACEMENTS)}, "
                                  f"got {self.placement!r}")
        sizes = {"radius": self.radius, "flute_length": self.flute_length,
                 "shank_radius": self.shank_radius, "holder_radius": self.holder_radius,
                 "holder_length": self.holder_length}
        for name, value in sizes.items():
            if not (np.isfinite(value) and value > 0):
                raise DataError(None, f"cutter {name} must be a finite number > 0 mm, got {value!r}")
        if not (np.isfinite(self.stick_out) and self.stick_out >= self.flute_length):
            raise DataError(None, f"cutter stick_out ({self.stick_out!r}) must be >= the flute "
                                  f"length ({self.flute_length!r})")
        if not (np.isfinite(self.flank_shift) and 0 <= self.flank_shift <= self.flute_length):
            raise DataError(None, f"flank_shift must be in [0, flute_length], got {self.flank_shift!r}")
        if self.side not in (1, -1):
            raise DataError(None, f"side must be +1 or -1, got {self.side!r}")

    def to_dict(self):
        return asdict(self)

    def axes(self, normal, travel):
        """Tool axes ``(K, 3)`` of the placement for contact normals and travel directions.

        Parameters
        ----------
        normal : (K, 3) float
            Unit surface normals at the contacts (outwards).
        travel : (K, 3) float
            Directions of travel (need not be unit or tangent; projected onto the tangent plane).
        """
        n = unit_rows(normal, "normal")
        if self.placement == "end":
            return n
        t = tangent_travel(n, travel)
        if self.placement == "flank":
            return self.side * t
        return unit_rows(self.side * np.cross(n, t), "across axis")

    def tcp(self, contact, normal, axis):
        """TCPs ``(K, 3)`` that put the cutter on the contacts with the given axes.

        ``normal`` is the normal the placement touches (the measured one, or the one the
        axis smoothing left, see :func:`deburr_lab.robot.build.build_toolpath`); flank and
        across: the axis must lie in its tangent plane.
        """
        p = np.asarray(contact, dtype=float)
        if self.placement == "end":
            return p.copy()
        return p + self.radius * np.asarray(normal, float) - self.flank_shift * np.asarray(axis, float)

    def place(self, contact, normal, travel):
        """``(tcp, axis)`` of the placement at contacts ``(K, 3)``."""
        axis = self.axes(normal, travel)
        return self.tcp(contact, unit_rows(normal, "normal"), axis), axis

    def with_placement(self, placement):
        """The same tool with another placement (None: this one)."""
        if placement is None or placement == self.placement:
            return self
        return replace(self, placement=placement)


def unit_rows(v, what="vector"):
    """Rows of ``v`` (K, 3) scaled to unit length; a zero or non-finite row is a DataError."""
    v = np.atleast_2d(np.asarray(v, dtype=float))
    norm = np.linalg.norm(v, axis=1, keepdims=True)
    if not (np.isfinite(v).all() and np.all(norm > _EPS_DIRECTION)):
        raise DataError(None, f"{what}: zero, NaN or inf direction")
    return v / norm


def tangent_travel(normal, travel):
    """Unit travel directions projected onto the tangent planes of ``normal`` (both (K, 3))."""
    n = np.asarray(normal, dtype=float)
    d = np.atleast_2d(np.asarray(travel, dtype=float))
    t = d - np.sum(d * n, axis=1, keepdims=True) * n
    return unit_rows(t, "travel direction (along the normal?)")


def positive(value, name, allow_none=False):
    """``value`` as a float if it is finite and > 0 (None passes when ``allow_none``), else a
    DataError naming ``name``."""
    if value is None and allow_none:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise DataError(None, f"{name} must be a number, got {value!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise DataError(None, f"{name} must be a finite number > 0, got {value!r}")
    return v


def slerp_rows(a, b, t):
    """Unit vectors between rows ``a`` and ``b`` at fractions ``t`` (normalised lerp of the
    great-circle points; exact slerp where the rows are not antiparallel)."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    t = np.asarray(t, float)[:, None]
    c = np.clip(np.sum(a * b, axis=-1, keepdims=True), -1.0, 1.0)
    omega = np.arccos(c)
    s = np.sin(omega)
    with np.errstate(invalid="ignore", divide="ignore"):
        wa = np.where(s > 1e-9, np.sin((1 - t) * omega) / s, 1 - t)
        wb = np.where(s > 1e-9, np.sin(t * omega) / s, t)
    v = wa * a + wb * b
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, v / np.maximum(norm, 1e-300), a)
