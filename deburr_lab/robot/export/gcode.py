"""5-axis G-code in the Siemens SINUMERIK 840D sl dialect: ``TRAORI`` with the tool vector ``A3 B3 C3``.

Conventions
-----------
- ``G1 X.. Y.. Z.. A3=.. B3=.. C3=.. F..`` per row: X, Y, Z the tool tip (TCP) in the
  workpiece frame, mm (4 decimals); ``--base`` (the part in the machine's workpiece frame) is
  applied to every point. The control's ``TRAORI`` orientation transformation with its tool
  length compensation (the tool's ``D`` offset) moves the rotary axes.
- ``A3 B3 C3``: the components of the tool direction vector (7 decimals), which in Siemens'
  definition "points towards the tool adapter" - from the tip into the spindle, the CSV's
  ``i, j, k`` as they are; ``ORIWKS`` (vector in the workpiece frame), ``ORIVECT`` (the
  orientation turns on a great circle between blocks). A vector leaves the rotation about the
  tool free; a spindle does not care.
- ``F`` in mm/min (``G94``, 3 decimals), modal: written when it changes. ``G64`` continuous path.
- ``--tool`` is recorded in a comment only: on a machine tool the tool length comes from the
  tool offset ``D`` of the active tool, and the program holds tool-tip points.
- Split programs (``--max-lines``): the main program calls ``<NAME>_P001``, ... - subprograms
  ``<NAME>_P001.SPF``, ... beside it, each ending with ``M17``.

Examples
--------
>>> import numpy as np
>>> from deburr_lab.robot.export import Move
>>> R = np.diag([1.0, -1.0, -1.0])            # tool z (approach) along -Z: axis +Z
>>> move(Move(np.array([100.0, 0, 50]), R, 20.0), None)
['G1 X100.0000 Y0.0000 Z50.0000 A3=0.0000000 B3=0.0000000 C3=1.0000000 F1200.000']
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.robot.export.frames import program_name, xyzabc

__all__ = ["EXT", "PART_EXT", "DEFAULT_MAX_LINES", "program_id", "part_id", "header", "footer",
           "move", "call", "read_program", "parse"]

EXT = ".MPF"
PART_EXT = ".SPF"
DEFAULT_MAX_LINES = None
# SINUMERIK program names: up to 24 characters; a part adds "_P001".
_NAME_LEN = 19

_NUM = r"[-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?"
_WORD = re.compile(r"(?P<key>A3|B3|C3|X|Y|Z|F)\s*=?\s*(?P<v>" + _NUM + ")", re.IGNORECASE)
_CALL = re.compile(r"^\s*(?P<name>[A-Z_][A-Z0-9_]*)\s*$")


def program_id(stem):
    return program_name(stem, _NAME_LEN, upper=True)


def part_id(stem, k):
    return f"{stem}_P{k:03d}"


def _f(v, digits):
    text = f"{v:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0.0 else text


def header(name, ctx, part):
    what = "a part of the program" if part else f"{ctx['n_moves']} G1 blocks"
    lines = [f"; {name}: deburr-lab export (issue 15): {what}, source {ctx['source'] or '-'}",
             "; SINUMERIK 840D sl, TRAORI: X Y Z tool tip in the workpiece frame (--base applied), mm;",
             "; A3 B3 C3 unit tool vector from the tip toward the tool adapter; F mm/min"]
    if not part:
        tool = ", ".join(_f(v, 4) for v in xyzabc(ctx["tool"]))
        lines += [f"; --tool {tool} (the tool length comes from the active D offset)",
                  "G17 G71 G90 G94 G64", "TRAORI", "ORIWKS", "ORIVECT"]
    return lines


def footer(name, ctx, part):
    return ["M17"] if part else ["TRAFOOF", "M30"]


def move(m, prev_speed):
    axis = -m.rotation[:, 2]
    x, y, z = m.position
    words = [f"G1 X{_f(x, 4)} Y{_f(y, 4)} Z{_f(z, 4)}",
             f"A3={_f(axis[0], 7)} B3={_f(axis[1], 7)} C3={_f(axis[2], 7)}"]
    if prev_speed is None or m.speed != prev_speed:
        words.append(f"F{m.speed * 60.0:.3f}")
    return [" ".join(words)]


def call(name):
    return name


def parse(text, source=None):
    """Blocks of one program: ``(positions, tool vectors, speeds mm/s, calls)``."""
    pos, vec, speed, calls = [], [], [], []
    feed = None
    state = {}
    for no, line in enumerate(text.splitlines(), start=1):
        stripped = line.split(";", 1)[0].strip()
        if not stripped:
            continue
        if stripped.upper().startswith("G1 ") or stripped.upper() == "G1":
            words = {m["key"].upper(): float(m["v"]) for m in _WORD.finditer(stripped[2:])}
            state.update(words)
            if "F" in words:
                feed = words["F"] / 60.0
            missing = [k for k in ("X", "Y", "Z", "A3", "B3", "C3") if k not in state]
            if missing or feed is None:
                raise DataError(source, f"line {no}: block without {', '.join(missing) or 'F'}")
            pos.append([state["X"], state["Y"], state["Z"]])
            vec.append([state["A3"], state["B3"], state["C3"]])
            speed.append(feed)
            continue
        m = _CALL.match(stripped)
        if m and m["name"] not in ("TRAORI", "ORIWKS", "ORIVECT", "TRAFOOF", "M30", "M17"):
            calls.append((len(pos), m["name"]))
    vec = np.asarray(vec, float).reshape(-1, 3)
    vec /= np.maximum(np.linalg.norm(vec, axis=1, keepdims=True), 1e-300)
    return np.asarray(pos, float).reshape(-1, 3), vec, np.asarray(speed, float), calls


def read_program(file):
    """Parse a written program and the subprograms it calls (``<NAME>.SPF`` beside it).

    Returns positions, ``axis`` (N, 3: the tool vectors), speeds; no rotation about the axis
    and no tool (the dialect has neither).
    """
    file = Path(file)
    pos, vec, speed, calls = parse(file.read_text(), file)
    pieces = [(pos, vec, speed)]
    for _, name in calls:
        part = file.with_name(name + PART_EXT)
        if not part.is_file():
            raise DataError(file, f"called subprogram {name} not found beside it ({part.name})")
        pieces.append(parse(part.read_text(), part)[:3])
    return {"position": np.vstack([p[0] for p in pieces]),
            "axis": np.vstack([p[1] for p in pieces]),
            "speed": np.concatenate([p[2] for p in pieces]), "tool": np.eye(4)}
