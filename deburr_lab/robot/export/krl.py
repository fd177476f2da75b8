"""KUKA KRL: a ``.src`` program of ``LIN`` moves to ``E6POS`` targets, ``$VEL.CP`` speeds.

Conventions
-----------
- Targets ``{E6POS: X, Y, Z, A, B, C}`` are TCP poses in ``$BASE = $NULLFRAME``: the robot's
  base (world) frame; ``--base`` (the part in that frame) is applied to every point.
  X, Y, Z in mm (4 decimals).
- A, B, C in degrees (5 decimals), KUKA's intrinsic Z-Y'-X'' Euler angles:
  ``R = Rz(A) Ry(B) Rx(C)`` (scipy ``as_euler("ZYX")``). At B = +/-90 degrees A and C are not
  unique; the written triple reproduces the rotation.
- The TCP frame is the one of :mod:`deburr_lab.robot.export.frames`: z from the spindle out
  through the tip (the CSV's tool axis is -z), x by the rotation-minimising rule. Calibrate the
  tool (``--tool``, written as ``$TOOL``) with that z (KUKA's default tool direction is X).
- ``$VEL.CP`` in m/s (6 decimals), written when the speed changes; ``C_DIS`` approximate
  positioning with ``$APO.CDIS`` 0.1 mm (points are ~0.25 mm apart), exact stop at the end of
  each file. The first ``LIN`` is the BCO run: start near the first target.
- Split programs (``--max-lines``): ``DEF <name>( )`` calls ``<name>_p001( )``, ... - global
  subprograms in ``<name>_p001.src``, ... beside it. KRL wants a file named as its ``DEF``: give
  ``--out`` a stem that is a valid name (letters, digits, ``_``, at most 19 characters).

Examples
--------
>>> import numpy as np
>>> from deburr_lab.robot.export import Move
>>> move(Move(np.array([100.0, 0, 50]), np.eye(3), 20.0), None)
['$VEL.CP = 0.020000', 'LIN {E6POS: X 100.0000, Y 0.0000, Z 50.0000, A 0.00000, B 0.00000, C 0.00000} C_DIS']
"""
from __future__ import annotations

import re

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.robot.export.frames import abc, matrix_from_abc, pose_matrix, program_name, read_with_parts, xyzabc

__all__ = ["EXT", "PART_EXT", "DEFAULT_MAX_LINES", "program_id", "part_id", "header", "footer", "move", "call",
           "read_program", "parse"]

EXT = ".src"
PART_EXT = ".src"
DEFAULT_MAX_LINES = None
# KRL names are at most 24 characters; a part adds "_p001".
_NAME_LEN = 19
_APO_CDIS_MM = 0.1

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_FRAME = (r"\{\s*X\s+(?P<x>NUM)\s*,\s*Y\s+(?P<y>NUM)\s*,\s*Z\s+(?P<z>NUM)\s*,\s*A\s+(?P<a>NUM)"
          r"\s*,\s*B\s+(?P<b>NUM)\s*,\s*C\s+(?P<c>NUM)\s*\}").replace("NUM", _NUM)
_LIN = re.compile(r"^\s*LIN\s*" + _FRAME.replace(r"\{", r"\{\s*E6POS\s*:", 1), re.IGNORECASE)
_VEL = re.compile(rf"^\s*\$VEL\.CP\s*=\s*(?P<v>{_NUM})", re.IGNORECASE)
_TOOL = re.compile(r"^\s*\$TOOL\s*=\s*" + _FRAME, re.IGNORECASE)
_CALL = re.compile(r"^\s*(?P<name>[A-Za-z_][A-Za-z0-9_]*)\s*\(\s*\)\s*$")


def program_id(stem):
    return program_name(stem, _NAME_LEN)


def part_id(stem, k):
    return f"{stem}_p{k:03d}"


def _frame(values):
    x, y, z, a, b, c = values
    return (f"{{X {x:.4f}, Y {y:.4f}, Z {z:.4f}, A {a:.5f}, B {b:.5f}, C {c:.5f}}}"
            .replace("-0.0000,", "0.0000,").replace("-0.00000,", "0.00000,"))


def header(name, ctx, part):
    what = "a part of the program" if part else f"{ctx['n_moves']} LIN moves"
    lines = ["&ACCESS RVP", "&REL 1", f"DEF {name}( )",
             f"; deburr-lab export (issue 15): {what}, source {ctx['source'] or '-'}",
             "; TCP poses in the robot base frame (--base applied), mm; A B C = Z-Y'-X'' degrees;",
             "; tool frame z from the spindle out through the tip; $VEL.CP in m/s"]
    if not part:
        lines += [";FOLD INI", "  BAS (#INITMOV, 0)", ";ENDFOLD (INI)",
                  f"$TOOL = {_frame(xyzabc(ctx['tool']))}", "$BASE = $NULLFRAME",
                  f"$APO.CDIS = {_APO_CDIS_MM:.4f}"]
    return lines


def footer(name, ctx, part):
    return ["END"]


def move(m, prev_speed):
    """Lines of one LIN move (a ``$VEL.CP`` line first when the speed changes)."""
    lines = []
    if prev_speed is None or m.speed != prev_speed:
        lines.append(f"$VEL.CP = {m.speed / 1000.0:.6f}")
    a, b, c = abc(m.rotation[None])[0]
    x, y, z = m.position
    target = _frame((x, y, z, a, b, c))
    lines.append(f"LIN {{E6POS: {target[1:]}" + ("" if m.exact else " C_DIS"))
    return lines


def call(name):
    return f"{name}( )"


def parse(text, source=None):
    """Moves of one KRL file: ``(positions, rotations, speeds, tool or None, calls)``.

    ``calls`` lists ``(index, name)``: a subprogram called before the move ``index``.
    """
    pos, rot, speed, calls = [], [], [], []
    tool, vel = None, None
    for no, line in enumerate(text.splitlines(), start=1):
        stripped = line.split(";", 1)[0].strip()
        if not stripped:
            continue
        m = _LIN.match(stripped)
        if m:
            if vel is None:
                raise DataError(source, f"line {no}: LIN before any $VEL.CP")
            v = [float(m[k]) for k in "xyzabc"]
            pos.append(v[:3])
            rot.append(matrix_from_abc(*v[3:]))
            speed.append(1000.0 * vel)
            continue
        m = _VEL.match(stripped)
        if m:
            vel = float(m["v"])
            continue
        m = _TOOL.match(stripped)
        if m:
            tool = pose_matrix([float(m[k]) for k in "xyzabc"])
            continue
        m = _CALL.match(stripped)
        if m and m["name"].upper() not in ("END",):
            calls.append((len(pos), m["name"]))
    return (np.asarray(pos, float).reshape(-1, 3), np.asarray(rot, float).reshape(-1, 3, 3),
            np.asarray(speed, float), tool, calls)


def read_program(file):
    """Parse a written program and the parts it calls (files ``<name>.src`` beside it)."""
    return read_with_parts(file, parse, PART_EXT, "subprogram")
