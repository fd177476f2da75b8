"""Robot and CNC programs from a tool path: KUKA KRL, ABB RAPID, URScript, Siemens 5-axis G-code.

:func:`export_program` writes one program file, or - past ``max_lines`` lines - a main program
that calls numbered parts ``<name>_p001``, ``<name>_p002``, ... written beside it as files of
those names (each at most ``max_lines`` lines; ``<name>`` is the file stem made a valid program
name). Every path row becomes one linear move to its TCP pose
(:mod:`.frames`: the part placed by ``base``, the orientation rule about the tool axis); the
move's speed is the row's ``feed_mm_s``, except that ``speed`` (when given) replaces it on the
air moves (approach, retract, link). Files are written atomically (parts first, the main
program last) and are byte-stable: the same path and options give the same bytes.

Each format module (:mod:`.krl`, :mod:`.rapid`, :mod:`.urscript`, :mod:`.gcode`) states its
frame and angle conventions and has a ``read_program`` that parses what was written (following
the calls into the parts) back into positions, rotations and speeds: the round-trip tests.

Examples
--------
>>> sorted(FORMATS)
['gcode', 'krl', 'rapid', 'urscript']
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from deburr_lab.errors import DataError
from deburr_lab.io.atomic import write_atomic
from deburr_lab.robot.export.frames import targets

__all__ = ["FORMATS", "export_program", "read_program", "Move", "get_format", "AIR_KINDS",
           "MIN_LINES"]

#: Format name -> module (``deburr_lab.robot.export.<module>``).
FORMATS = {"krl": "krl", "rapid": "rapid", "urscript": "urscript", "gcode": "gcode"}
#: Row kinds moved at ``speed`` (when given): moves in the air.
AIR_KINDS = ("approach", "retract", "link")
#: Smallest ``max_lines``: a part's head and tail plus a few moves.
MIN_LINES = 20


@dataclass(frozen=True)
class Move:
    """One linear move: TCP position (mm) and rotation (3, 3) in the robot's base frame, speed
    (mm/s), whether the controller must stop exactly there (the last move of a file), and the
    distance to the nearer neighbouring target (mm; formats that blend keep within it)."""

    position: np.ndarray
    rotation: np.ndarray
    speed: float
    exact: bool = False
    gap: float = float("inf")

    def stop(self):
        """The same move, stopping exactly."""
        return Move(self.position, self.rotation, self.speed, True, self.gap)


def get_format(name):
    """The format module for ``name`` (DataError listing the formats for an unknown one)."""
    key = str(name).strip().lower()
    if key not in FORMATS:
        raise DataError(None, f"unknown format {name!r}; use one of {', '.join(sorted(FORMATS))}")
    return importlib.import_module(f"{__name__}.{FORMATS[key]}")


def _speeds(path, speed):
    feed = np.asarray(path.feed, dtype=float).copy()
    if speed is not None:
        if not (np.isfinite(speed) and speed > 0):
            raise DataError(None, f"--speed must be a finite number > 0 mm/s, got {speed!r}")
        feed[np.isin(path.kind, AIR_KINDS)] = float(speed)
    return feed


def export_program(path, fmt, out, base=None, tool=None, max_lines=None, speed=None, source=None):
    """Write the robot program of a tool path.

    Parameters
    ----------
    path : RobotPath
        Validated tool path (part frame, mm).
    fmt : {"krl", "rapid", "urscript", "gcode"}
    out : str or os.PathLike
        Main program file.
    base : (4, 4) float, optional
        The part frame in the robot's base frame (default identity).
    tool : (4, 4) float, optional
        The TCP in the flange frame, declared in the program (default identity).
    max_lines : int, optional
        Longest file; longer programs are split (default: the format's ``DEFAULT_MAX_LINES``,
        None = never).
    speed : float, optional
        mm/s of the air moves.
    source : str, optional
        Named in the program's header comment.

    Returns
    -------
    list of pathlib.Path
        The files written, the main program first.
    """
    module = get_format(fmt)
    path.validate(source)
    base = np.eye(4) if base is None else np.asarray(base, dtype=float)
    tool = np.eye(4) if tool is None else np.asarray(tool, dtype=float)
    if max_lines is None:
        max_lines = getattr(module, "DEFAULT_MAX_LINES", None)
    if max_lines is not None and int(max_lines) < MIN_LINES:
        raise DataError(source, f"--max-lines must be at least {MIN_LINES}, got {max_lines!r}")
    pos, rot = targets(path, base)
    feed = _speeds(path, speed)
    step = np.linalg.norm(np.diff(pos, axis=0), axis=1)
    gap = np.minimum(np.concatenate([[np.inf], step]), np.concatenate([step, [np.inf]]))
    moves = [Move(p, R, float(f), gap=float(g)) for p, R, f, g in zip(pos, rot, feed, gap)]
    out = Path(out)
    stem = module.program_id(out.stem)
    ctx = {"tool": tool, "base": base, "source": source or path.meta.get("source") or "",
           "n_moves": len(moves), "format": module.__name__.rsplit(".", 1)[-1]}
    whole = _file_lines(module, stem, moves, ctx, part=False)
    if max_lines is None or len(whole) <= int(max_lines):
        write_atomic(out, _encode(whole))
        return [out]
    parts = _pack(module, stem, moves, ctx, int(max_lines))
    names = [module.part_id(stem, k) for k in range(1, len(parts) + 1)]
    files = [out.with_name(n + module.PART_EXT) for n in names]
    main = (module.header(stem, ctx, part=False) + [module.call(n) for n in names]
            + module.footer(stem, ctx, part=False))
    if len(main) > int(max_lines):
        raise DataError(source, f"{len(parts)} parts do not fit a main program of "
                                f"--max-lines {max_lines}; allow more lines")
    for f, lines in zip(files, parts):
        write_atomic(f, _encode(lines))
    write_atomic(out, _encode(main))
    return [out] + files


def _encode(lines):
    return ("\n".join(lines) + "\n").encode("ascii")


def _file_lines(module, name, moves, ctx, part):
    body = []
    prev = None
    for k, m in enumerate(moves):
        body += module.move(m.stop() if k == len(moves) - 1 else m, prev)
        prev = m.speed
    return module.header(name, ctx, part=part) + body + module.footer(name, ctx, part=part)


def _pack(module, stem, moves, ctx, max_lines):
    """Split the moves into parts of at most ``max_lines`` lines each; every part restates its
    speed at its first move and stops exactly at its last (the call returns before the next)."""
    parts, k, start = [], 1, 0
    while start < len(moves):
        name = module.part_id(stem, k)
        head, foot = module.header(name, ctx, part=True), module.footer(name, ctx, part=True)
        room = max_lines - len(head) - len(foot)
        used, prev, stop = 0, None, start
        while stop < len(moves):
            n = len(module.move(moves[stop], prev))
            if used + n > room:
                break
            used, prev, stop = used + n, moves[stop].speed, stop + 1
        if stop == start:
            raise DataError(ctx.get("source") or None,
                            f"--max-lines {max_lines} leaves no room for a move")
        body, prev = [], None
        for j in range(start, stop):
            m = moves[j]
            body += module.move(m.stop() if j == stop - 1 else m, prev)
            prev = m.speed
        parts.append(head + body + foot)
        start, k = stop, k + 1
    return parts


def read_program(fmt, file):
    """Parse a program written by :func:`export_program` (main and parts) - the round trip.

    Returns
    -------
    dict
        ``position`` (N, 3) mm and ``rotation`` (N, 3, 3) in the base frame, ``speed`` (N,)
        mm/s, ``tool`` (4, 4) as declared (gcode: identity, see :mod:`.gcode`).
    """
    return get_format(fmt).read_program(file)
