"""ABB RAPID: a ``.mod`` module of ``MoveL`` moves to robtargets with quaternions.

Conventions
-----------
- ``MoveL [[x,y,z],[q1,q2,q3,q4],[0,0,0,0],[9E9,...]], [v_tcp,500,5000,1000], z0,
  tDeburr\\WObj:=wobj0``: TCP poses in ``wobj0`` - the robot's base frame; ``--base`` (the part in
  that frame) is applied to every point. x, y, z in mm (4 decimals).
- Orientation as a unit quaternion in ABB's order q1..q4 = w, x, y, z (8 decimals), written
  with q1 >= 0 (q and -q are the same rotation).
- The TCP frame is the one of :mod:`deburr_lab.robot.export.frames`: z from the spindle out
  through the tip (the CSV's tool axis is -z; ABB's tool z is the approach direction), x by the
  rotation-minimising rule.
- ``--tool`` is the ``tframe`` of ``PERS tooldata tDeburr`` (robhold TRUE, 1 kg load at 1 mm
  along z: set the real load before running). ``ConfL \\Off``: the robot picks the axis
  configuration (none is known from a tool path).
- Speed: an inline ``speeddata`` per move, v_tcp = the row's speed in mm/s (3 decimals); zone
  ``z0`` (0.3 mm), ``fine`` at the end of each file.
- Split programs (``--max-lines``): ``PROC main()`` calls ``<name>_p001;``, ...: procedures of
  the modules ``<name>_p001.mod``, ... beside it (load them all into the task).

Examples
--------
>>> import numpy as np
>>> from deburr_lab.robot.export import Move
>>> print(move(Move(np.array([100.0, 0, 50]), np.eye(3), 20.0), None)[0].strip())  # doctest: +NORMALIZE_WHITESPACE
MoveL [[100.0000,0.0000,50.0000],[1.00000000,0.00000000,0.00000000,0.00000000],[0,0,0,0],[9E9,9E9,9E9,9E9,9E9,9E9]],[20.000,500,5000,1000],z0,tDeburr\\WObj:=wobj0;
"""
from __future__ import annotations

import re

import numpy as np

from deburr_lab.robot.export.frames import matrix_from_wxyz, program_name, quaternion_wxyz, read_with_parts

__all__ = ["EXT", "PART_EXT", "DEFAULT_MAX_LINES", "program_id", "part_id", "header", "footer",
           "move", "call", "read_program", "parse"]

EXT = ".mod"
PART_EXT = ".mod"
DEFAULT_MAX_LINES = None
# RAPID identifiers are at most 32 characters; a part adds "_p001".
_NAME_LEN = 27
_TOOL_NAME = "tDeburr"

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_MOVE = re.compile(
    r"^\s*MoveL\s*\[\s*\[(?P<p>[^\]]*)\]\s*,\s*\[(?P<q>[^\]]*)\]\s*,\s*\[[^\]]*\]\s*,\s*\[[^\]]*\]\s*\]"
    r"\s*,\s*\[\s*(?P<v>" + _NUM + r")\s*,", re.IGNORECASE)
_TOOL = re.compile(r"^\s*PERS\s+tooldata\s+\w+\s*:=\s*\[\s*\w+\s*,\s*\[\s*\[(?P<p>[^\]]*)\]\s*,"
                   r"\s*\[(?P<q>[^\]]*)\]", re.IGNORECASE)
_CALL = re.compile(r"^\s*(?P<name>[A-Za-z][A-Za-z0-9_]*)\s*;\s*$")


def program_id(stem):
    return program_name(stem, _NAME_LEN)


def part_id(stem, k):
    return f"{stem}_p{k:03d}"


def _numbers(values, digits):
    return ",".join(f"{v:.{digits}f}".replace(f"-{0:.{digits}f}", f"{0:.{digits}f}") for v in values)


def header(name, ctx, part):
    what = "a part of the program" if part else f"{ctx['n_moves']} MoveL moves"
    lines = [f"MODULE {name}",
             f"  ! deburr-lab export (issue 15): {what}, source {ctx['source'] or '-'}",
             "  ! TCP poses in the robot base frame (--base applied), mm; quaternions q1..q4 = w,x,y,z;",
             "  ! tool frame z from the spindle out through the tip"]
    if part:
        return lines + [f"  PROC {name}()"]
    T = ctx["tool"]
    q = quaternion_wxyz(T[None, :3, :3])[0]
    lines += [f"  PERS tooldata {_TOOL_NAME} := [TRUE,[[{_numbers(T[:3, 3], 4)}],"
              f"[{_numbers(q, 8)}]],[1,[0,0,1],[1,0,0,0],0,0,0]];",
              "  PROC main()", "    ConfL \\Off;"]
    return lines


def footer(name, ctx, part):
    return ["  ENDPROC", "ENDMODULE"]


def move(m, prev_speed):
    q = quaternion_wxyz(m.rotation[None])[0]
    zone = "fine" if m.exact else "z0"
    return [f"    MoveL [[{_numbers(m.position, 4)}],[{_numbers(q, 8)}],[0,0,0,0],"
            f"[9E9,9E9,9E9,9E9,9E9,9E9]],[{m.speed:.3f},500,5000,1000],{zone},"
            f"{_TOOL_NAME}\\WObj:=wobj0;"]


def call(name):
    return f"    {name};"


def parse(text, source=None):
    """Moves of one RAPID module: ``(positions, rotations, speeds, tool or None, calls)``."""
    pos, quat, speed, calls = [], [], [], []
    tool = None
    for line in text.splitlines():
        stripped = line.split("!", 1)[0].strip()
        if not stripped:
            continue
        m = _MOVE.match(stripped)
        if m:
            pos.append([float(v) for v in m["p"].split(",")])
            quat.append([float(v) for v in m["q"].split(",")])
            speed.append(float(m["v"]))
            continue
        m = _TOOL.match(stripped)
        if m:
            tool = np.eye(4)
            tool[:3, 3] = [float(v) for v in m["p"].split(",")]
            tool[:3, :3] = matrix_from_wxyz([float(v) for v in m["q"].split(",")])[0]
            continue
        m = _CALL.match(stripped)
        if m and m["name"].upper() not in ("ENDPROC", "ENDMODULE"):
            calls.append((len(pos), m["name"]))
    rot = matrix_from_wxyz(quat) if quat else np.empty((0, 3, 3))
    return np.asarray(pos, float).reshape(-1, 3), rot, np.asarray(speed, float), tool, calls


def read_program(file):
    """Parse a written module and the part modules it calls (``<name>.mod`` beside it)."""
    return read_with_parts(file, parse, PART_EXT, "procedure")
