"""The files of ``deburr-lab inspect``: written together, atomically, byte-stable.

Everything goes into a fresh temporary folder beside ``DIR`` first; only when every file is
written are they moved into ``DIR`` (``os.replace``, one rename each; a new ``DIR`` is one
rename), so a failure leaves nothing half-written. Floats are rounded (transform 1e-12,
millimetres 1e-6) so that the same input and seed give the same bytes.

Other stages add files through :data:`EXTRA_WRITERS`: callables ``(result, options) ->
{file name: bytes}`` run after the four files of the contract, into the same temporary folder
(so they are all-or-nothing with it). The robot tool path of issue 15 comes in as ``toolpath``
(a :class:`deburr_lab.inspect.toolpath.ToolpathResult`): ``toolpath.csv``, ``toolpath.json``, its
figures and scene go into the same temporary folder, and its section into ``report.html``.
"""
import io
import json
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np

from deburr_lab.inspect.records import registration_dict
from deburr_lab.inspect.regions3d import BURR_COLUMNS
from deburr_lab.inspect.report import write_report
from deburr_lab.inspect.toolpath import report_section, toolpath_files
from deburr_lab.io.atomic import write_npz

__all__ = ["burrs_csv", "points_npz", "write_outputs", "EXTRA_WRITERS"]

#: ``[(result, options) -> {name: bytes}]``; see the module docstring.
EXTRA_WRITERS = []


def burrs_csv(rows):
    """``burrs.csv`` bytes: :data:`BURR_COLUMNS`, one row per 3D burr."""
    out = io.StringIO()
    out.write(",".join(BURR_COLUMNS) + "\n")
    for row in rows:
        cells = []
        for key in BURR_COLUMNS:
            v = row[key]
            cells.append(str(int(v)) if isinstance(v, (int, np.integer)) else f"{float(v):.6f}")
        out.write(",".join(cells) + "\n")
    return out.getvalue().encode("ascii")


def points_npz(result):
    """``points.npz`` bytes (stored members, fixed timestamps)."""
    return write_npz(result.arrays())


def _json_bytes(obj):
    return (json.dumps(obj, indent=1, allow_nan=False) + "\n").encode("ascii")


def write_outputs(result, out, report=True, options=None, toolpath=None):
    """Write the inspection's files into folder ``out`` (created); returns their paths.

    Parameters
    ----------
    result : InspectResult
    out : str or os.PathLike
    report : bool
        Also ``report.html`` and its figures.
    options : dict, optional
        Handed to :data:`EXTRA_WRITERS`.
    toolpath : ToolpathResult, optional
        The checked robot path (:func:`deburr_lab.inspect.toolpath.plan_toolpath`): its files
        (:func:`~deburr_lab.inspect.toolpath.toolpath_files`; figures only with ``report``) and
        its section of the report.
    """
    out = Path(out)
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise FileNotFoundError(f"output folder's parent {str(parent)!r} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=parent))
    try:
        files = {"registration.json": _json_bytes(registration_dict(result)),
                 "points.npz": points_npz(result), "burrs.csv": burrs_csv(result.burrs)}
        for name, data in files.items():
            (tmp / name).write_bytes(data)
        extra = ""
        if toolpath is not None:
            tp_files = toolpath_files(toolpath, result, figures=report, scene=report)
            for name, data in tp_files.items():
                (tmp / name).write_bytes(data)
            extra = report_section(toolpath, names=tuple(tp_files))
        if report:
            write_report(result, tmp, extra_html=extra)
        for writer in EXTRA_WRITERS:
            for name, data in writer(result, options or {}).items():
                (tmp / name).write_bytes(data)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o777 & ~umask)
        for p in tmp.iterdir():
            os.chmod(p, 0o666 & ~umask)
        if not out.exists():
            os.replace(tmp, out)
            return sorted(out.iterdir())
        for p in sorted(tmp.iterdir()):
            os.replace(p, out / p.name)
        return sorted(out / p.name for p in sorted(out.iterdir()))
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
