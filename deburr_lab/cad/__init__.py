"""CAD side of the method (paper Sec. 2.1): deburring regions on a mesh, section frames along them,
multi-plane cuts; the simulated laser line sensor lives in :mod:`deburr_lab.cad.sensor`."""
from deburr_lab.cad.regions import (
    Region,
    gate_region,
    parting_line,
    parting_line_from_polyline,
    resample_path,
    sharp_edges,
)
from deburr_lab.cad.sections import Section, cut_sections, section_frames, split_section

__all__ = [
    'Region',
    'sharp_edges',
    'parting_line',
    'parting_line_from_polyline',
    'gate_region',
    'resample_path',
    'section_frames',
    'Section',
    'cut_sections',
    'split_section',
]
