"""From burrs to a robot program (issue 15): 3D tool paths, modifiers, checks against the part,
and export to KUKA KRL, ABB RAPID, URScript and 5-axis G-code.

- :mod:`~deburr_lab.robot.tool` - the cutter and the two placements of Fig. 7;
- :mod:`~deburr_lab.robot.path` - :class:`RobotPath` (the tool-path CSV) and :class:`BurrSpan`;
- :mod:`~deburr_lab.robot.modifiers`, :mod:`~deburr_lab.robot.build` - spacing, axis smoothing,
  lead arcs, passes, feed, ordering, bow loops, links; :func:`build_toolpath`;
- :mod:`~deburr_lab.robot.collision` - gouge and holder checks against a mesh;
- :mod:`~deburr_lab.robot.removal` - simulated removal of the burr volume (dexels);
- :mod:`~deburr_lab.robot.export` - robot and CNC programs; :mod:`deburr_lab.cli.export` the
  ``deburr-lab export`` command.

Names are imported lazily so that the command line starts fast.
"""
import importlib

_EXPORTS = {
    "Cutter": "tool", "PLACEMENTS": "tool",
    "RobotPath": "path", "BurrSpan": "path", "read_toolpath_csv": "path", "COLUMNS": "path",
    "KINDS": "path",
    "PathOptions": "build", "build_toolpath": "build", "spans_from_sweep": "build",
    "check_path": "collision", "CollisionReport": "collision",
    "simulate_removal": "removal", "removal_from_points": "removal", "RemovalReport": "removal",
    "export_program": "export", "FORMATS": "export",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(importlib.import_module(f"{__name__}.{_EXPORTS[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
