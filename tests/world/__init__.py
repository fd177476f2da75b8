"""An independent test world: LJ-X8080-like profiles with truth, built without deburr_lab.

``from tests.world import make_profile, make_scan`` (see :mod:`tests.world.generator`).
"""
from tests.world.generator import (
                                   SIGMA_RANGE,
                                   WorldProfile,
                                   WorldScan,
                                   default_model,
                                   make_profile,
                                   make_scan,
)
from tests.world.shapes import FAMILY_HINT, MULTI_LEVEL, SHAPES

__all__ = ["SIGMA_RANGE", "WorldProfile", "WorldScan", "default_model", "make_profile",
           "make_scan", "FAMILY_HINT", "MULTI_LEVEL", "SHAPES"]
