"""Universal Robots URScript: ``movel(p[x, y, z, rx, ry, rz], a, v, r)`` in metres and rotation vectors.

Conventions
-----------
- ``p[x, y, z, rx, ry, rz]``: TCP poses in the robot's base frame; ``--base`` (the part in that
  frame) is applied to every point. x, y, z in metres (7 decimals: 0.1 um).
- ``rx, ry, rz``: the rotation vector (axis times angle, radians, 7 decimals) of the TCP frame,
  scipy's ``as_rotvec`` (angle in [0, pi]).
- The TCP frame is the one of :mod:`deburr_lab.robot.export.frames`: z from the spindle out
  through the tip (UR's tool z is the approach direction; the CSV's tool axis is -z), x by the
  rotation-minimising rule. ``--tool`` is written as ``set_tcp(p[...])`` (metres, rotation
  vector).
- ``v`` in m/s (6 decimals), ``a = 0.5`` m/s^2; blend radius ``r`` 0.1 mm, at most 0.4 of the
  distance to the nearer neighbouring target (blends must not overlap), 0 at the end of each
  file.
- Split programs (``--max-lines``; default 2,000 lines, since older controllers destabilise past a
  few thousand): ``def <name>():`` calls ``<name>_p001()``, ... defined in ``<name>_p001.script``,
  ... beside it. URScript has no include: load the parts before the main program (PolyScope
  ``Script`` nodes in order, or send the files one after another).

Examples
--------
>>> import numpy as np
>>> from deburr_lab.robot.export import Move
>>> move(Move(np.array([100.0, 0, 50]), np.eye(3), 20.0), None)
['  movel(p[0.1000000, 0.0000000, 0.0500000, 0.0000000, 0.0000000, 0.0000000], a=0.5, v=0.020000, r=0.0001)']
"""
from __future__ import annotations

import re

import numpy as np

from deburr_lab.robot.export.frames import matrix_from_rotvec, program_name, read_with_parts, rotvec

__all__ = ["EXT", "PART_EXT", "DEFAULT_MAX_LINES", "program_id", "part_id", "header", "footer",
           "move", "call", "read_program", "parse"]

EXT = ".script"
PART_EXT = ".script"
DEFAULT_MAX_LINES = 2000
_NAME_LEN = 40
_ACCEL = 0.5        # m/s^2: gentle for a spindle on a cobot
_BLEND_M = 1e-4     # 0.1 mm: below half the 0.25 mm point spacing of a cut

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_POSE = r"p\[(?P<pose>[^\]]*)\]"
_MOVEL = re.compile(r"^\s*movel\(\s*" + _POSE + r"\s*,[^)]*?\bv\s*=\s*(?P<v>" + _NUM + r")")
_TCP = re.compile(r"^\s*set_tcp\(\s*" + _POSE)
_CALL = re.compile(r"^\s*(?P<name>[A-Za-z_][A-Za-z0-9_]*)\(\s*\)\s*$")


def program_id(stem):
    return program_name(stem, _NAME_LEN)


def part_id(stem, k):
    return f"{stem}_p{k:03d}"


def _pose(position_mm, R):
    v = np.concatenate([np.asarray(position_mm, float) / 1000.0, rotvec(R[None])[0]]) + 0.0
    return "p[" + ", ".join(f"{x:.7f}".replace("-0.0000000", "0.0000000") for x in v) + "]"


def header(name, ctx, part):
    what = "a part of the program" if part else f"{ctx['n_moves']} movel moves"
    lines = [f"def {name}():",
             f"  # deburr-lab export (issue 15): {what}, source {ctx['source'] or '-'}",
             "  # TCP poses in the robot base frame (--base applied), m; rotation vectors in rad;",
             "  # tool frame z from the spindle out through the tip"]
    if not part:
        T = ctx["tool"]
        lines.append(f"  set_tcp({_pose(T[:3, 3], T[:3, :3])})")
    return lines


def footer(name, ctx, part):
    return ["end"]


def move(m, prev_speed):
    # a blend longer than half a segment would overlap the next one: the controller stops
    r = 0.0 if m.exact else min(_BLEND_M, 0.4e-3 * m.gap)
    r = 0.0 if r < 1e-6 else round(r, 6)
    return [f"  movel({_pose(m.position, m.rotation)}, a={_ACCEL}, v={m.speed / 1000.0:.6f}, "
            f"r={r:g})"]


def call(name):
    return f"  {name}()"


def parse(text, source=None):
    """Moves of one script: ``(positions mm, rotations, speeds mm/s, tool or None, calls)``."""
    pos, rv, speed, calls = [], [], [], []
    tool = None
    for line in text.splitlines():
        stripped = line.split("#", 1)[0].strip()
        if not stripped:
            continue
        m = _MOVEL.match(stripped)
        if m:
            v = [float(x) for x in m["pose"].split(",")]
            pos.append([1000.0 * x for x in v[:3]])
            rv.append(v[3:])
            speed.append(1000.0 * float(m["v"]))
            continue
        m = _TCP.match(stripped)
        if m:
            v = [float(x) for x in m["pose"].split(",")]
            tool = np.eye(4)
            tool[:3, 3] = [1000.0 * x for x in v[:3]]
            tool[:3, :3] = matrix_from_rotvec(v[3:])[0]
            continue
        m = _CALL.match(stripped)
        if m:
            calls.append((len(pos), m["name"]))
    rot = matrix_from_rotvec(rv) if rv else np.empty((0, 3, 3))
    return np.asarray(pos, float).reshape(-1, 3), rot, np.asarray(speed, float), tool, calls


def read_program(file):
    """Parse a written script and the part scripts it calls (``<name>.script`` beside it)."""
    return read_with_parts(file, parse, PART_EXT, "function")
