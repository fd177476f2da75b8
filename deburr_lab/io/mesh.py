"""CAD meshes (STL, PLY, OBJ, OFF via trimesh), converted to mm once, at load."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError

__all__ = ['UNIT_SCALE', 'KNOWN_UNITS', 'load_mesh']


# Millimetres per unit; meshes are converted once, at load.
UNIT_SCALE = {"mm": 1.0, "inch": 25.4, "m": 1000.0}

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
    """Load a triangle mesh (STL, OBJ, PLY) and convert it to mm.

    Parameters
    ----------
    path : str or os.PathLike
        Mesh file. Scenes with several bodies are concatenated into one mesh.
    units : {"mm", "inch", "m"} or float, optional
        Unit of the file's coordinates (a float is taken as mm per unit). None looks the file
        name up in :data:`KNOWN_UNITS`; a file that is not there must state its units.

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
