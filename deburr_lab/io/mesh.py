"""CAD meshes (STL, PLY, OBJ, OFF via trimesh; STEP via cascadio), converted to mm once, at load."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

__all__ = ['UNIT_SCALE', 'KNOWN_UNITS', 'load_mesh', 'step_length_unit']


# Millimetres per unit; meshes are converted once, at load.
UNIT_SCALE = {"mm": 1.0, "inch": 25.4, "m": 1000.0, "um": 0.001}

STEP_SUFFIXES = (".step", ".stp")
# cascadio (OpenCASCADE) tessellates a STEP solid into glTF, whose unit is the metre whatever
# the file declares (glTF 2.0 spec, "Units": metres); trimesh reports it as mesh.units.
_GLTF_MM = {"meters": 1000.0, "m": 1000.0, "millimeters": 1.0, "mm": 1.0}

# Units of the bundled CAD files (STL carries no unit tag): read from their extents, see
# data/README.md. fandisk.obj is in arbitrary units (about 1.7 wide); we state "inch" so the
# part is about 43 mm wide, the size of a small machined part.
KNOWN_UNITS = {
    "featuretype.stl": "inch",
    "angle_block.stl": "inch",
    "idler_riser.stl": "inch",
    "plate_holes.stl": "mm",
    "fandisk.obj": "inch",
    "sick_mesh_hinge.ply": "mm",
}

def load_mesh(path, units=None):
    """Load a triangle mesh (STL, OBJ, PLY, OFF; STEP through cascadio) and convert it to mm.

    Parameters
    ----------
    path : str or os.PathLike
        Mesh file. Scenes with several bodies are concatenated into one mesh.
    units : {"mm", "inch", "m"} or float, optional
        Unit of the file's coordinates (a float is taken as mm per unit). None looks the file
        name up in :data:`KNOWN_UNITS`; a file that is not there must state its units. A STEP
        file declares its own unit: ``units`` may be omitted or must agree with it.

    Returns
    -------
    mesh : trimesh.Trimesh
        Vertices in mm. ``mesh.metadata`` holds ``units="mm"``, ``source_units``,
        ``scale`` (mm per file unit), ``source`` and ``watertight``. A mesh that is not
        watertight is returned as it is (no warning): its sections may be open polylines, and
        :attr:`Section.closed` says so.

    Raises
    ------
    DataError
        Missing, unreadable, empty or non-mesh file, or unknown units.
    """
    import trimesh

    path = Path(path)
    if not path.is_file():
        raise DataError(path, "mesh file not found")
    if path.suffix.lower() in STEP_SUFFIXES:
        return _load_step(path, units)
    if units is None:
        units = KNOWN_UNITS.get(path.name.lower())
        if units is None:
            raise DataError(path, "units unknown for this file: pass units='mm', 'inch' or 'm'")
    if isinstance(units, str):
        if units not in UNIT_SCALE:
            raise DataError(path, f"unknown units {units!r}; use one of {sorted(UNIT_SCALE)}")
        scale = UNIT_SCALE[units]
    else:
        scale = float(units)
        if not np.isfinite(scale) or scale <= 0:
            raise DataError(path, f"units scale must be a positive number of mm, got {units!r}")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # trimesh raises many types for bad files
        raise DataError(path, f"cannot read mesh: {type(exc).__name__}: {exc}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise DataError(path, "file holds no triangles (empty or not a mesh)")
    if not np.all(np.isfinite(loaded.vertices)):
        raise DataError(path, "mesh has non-finite vertex coordinates")
    mesh = trimesh.Trimesh(vertices=np.asarray(loaded.vertices, float) * scale,
                           faces=np.asarray(loaded.faces), process=True)
    if len(mesh.faces) == 0:
        raise DataError(path, "mesh has only degenerate triangles")
    mesh.metadata.update(units="mm", source_units=units if isinstance(units, str) else "scale",
                         scale=scale, source=str(path), watertight=bool(mesh.is_watertight))
    return mesh


def step_length_unit(path):
    """The length unit a STEP file declares: ``"inch"``, ``"mm"`` or ``"m"`` (None if none).

    >>> import tempfile, os
    >>> f = tempfile.NamedTemporaryFile("w", suffix=".step", delete=False)
    >>> _ = f.write("#1=( LENGTH_UNIT() NAMED_UNIT(*) SI_UNIT(.MILLI.,.METRE.) );"); f.close()
    >>> step_length_unit(f.name); os.unlink(f.name)
    'mm'
    """
    import re

    text = Path(path).read_bytes().decode("latin-1").upper().replace(" ", "")
    if re.search(r"CONVERSION_BASED_UNIT\('INCH'", text):
        return "inch"
    if "SI_UNIT(.MILLI.,.METRE.)" in text:
        return "mm"
    if "SI_UNIT($,.METRE.)" in text:
        return "m"
    return None


def _load_step(path, units):
    """A STEP solid through cascadio, in mm (its coordinates arrive in metres, see _GLTF_MM)."""
    import importlib.util

    import trimesh

    if importlib.util.find_spec("cascadio") is None:
        raise DataError(path, "reading STEP files needs the optional package cascadio: "
                              "pip install cascadio (pinned in environment.txt)")
    declared = step_length_unit(path)
    if units is not None and declared is not None and units != declared:
        raise DataError(path, f"the file declares its length unit as {declared!r}, not "
                              f"{units!r}; leave the units out for a STEP file")
    try:
        loaded = trimesh.load(str(path), force="mesh", process=True)
    except Exception as exc:  # OpenCASCADE and trimesh raise many types for bad files
        raise DataError(path, f"cannot read STEP: {type(exc).__name__}: {exc}") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise DataError(path, "STEP file holds no solid that tessellates to triangles")
    unit = str(getattr(loaded, "units", None) or "meters").lower()
    if unit not in _GLTF_MM:
        raise DataError(path, f"cascadio returned unknown units {unit!r}")
    scale = _GLTF_MM[unit]
    mesh = trimesh.Trimesh(vertices=np.asarray(loaded.vertices, float) * scale,
                           faces=np.asarray(loaded.faces), process=True)
    mesh.metadata.update(units="mm", source_units=declared or "unknown", scale=scale,
                         source=str(path), watertight=bool(mesh.is_watertight))
    return mesh
