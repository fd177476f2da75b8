"""Inspect a scan against a CAD model or a golden part (issue 14).

Stages, one module each: :mod:`~deburr_lab.inspect.scanpoints` (any scan as 3D points, with the
map back to the file's order), :mod:`~deburr_lab.inspect.reference` (mesh or golden scan as the
nominal surface), :mod:`~deburr_lab.inspect.segment` (ROI / automatic part segmentation),
:mod:`~deburr_lab.inspect.registration` (coarse FPFH + RANSAC, fine Tukey ICP, checks),
:mod:`~deburr_lab.inspect.nominal` (per-section nominal with a bounded fit),
:mod:`~deburr_lab.inspect.regions3d` (3D burrs), :mod:`~deburr_lab.inspect.pipeline`
(:func:`inspect`), :mod:`~deburr_lab.inspect.outputs` and :mod:`~deburr_lab.inspect.report`
(files), :mod:`~deburr_lab.inspect.simulate` (known answers), :mod:`deburr_lab.cli.inspect` (the command).
"""
from deburr_lab.inspect.pipeline import InspectResult, check_registration, inspect
from deburr_lab.inspect.reference import MeshReference, ScanReference, load_reference
from deburr_lab.inspect.registration import Registration, RegistrationError, register
from deburr_lab.inspect.scanpoints import ScanPoints, from_scan, read_scan_points

__all__ = ["inspect", "InspectResult", "check_registration", "MeshReference", "ScanReference",
           "load_reference", "Registration", "RegistrationError", "register", "ScanPoints",
           "from_scan", "read_scan_points"]
