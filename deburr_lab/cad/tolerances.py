"""Geometric tolerances of the CAD stage, in one place."""
from __future__ import annotations

# Tolerances, in one place.
EPS_LENGTH = 1e-9      # mm; shorter path steps are repeated points and are dropped

EPS_DIRECTION = 1e-6   # norms below this mean "no direction" (up parallel to the tangent)

EPS_POINT = 1e-9       # mm; section points closer than this are one point (float round-off)

TURN_COLLINEAR = 1e-7  # rad; smaller turns are round-off on a straight edge
