"""Cutter placement on the nominal contour (paper Sec. 2.3 step 3, Fig. 7) and its gouge check."""
from deburr_lab.toolpath.cutter import cutter_path
from deburr_lab.toolpath.gouge import GougeReport, gouge_check
from deburr_lab.toolpath.path import TOL, ToolPath

__all__ = [
    'ToolPath',
    'GougeReport',
    'cutter_path',
    'gouge_check',
    'TOL',
]
