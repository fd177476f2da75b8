"""``deburr-lab export``: a tool-path CSV -> a KUKA, ABB, UR or 5-axis CNC program (issue 15).

::

    deburr-lab export TOOLPATH.csv --format krl|rapid|urscript|gcode --out FILE
                      [--base X,Y,Z,A,B,C] [--tool X,Y,Z[,A,B,C]] [--max-lines N] [--speed MM_S]

``--base``: the part (the CSV's frame) in the robot's base frame, mm and KUKA A,B,C degrees
(intrinsic Z-Y'-X'') whatever the format; ``--tool``: the TCP in the flange frame, declared in the
program; ``--max-lines``: split longer programs into a main program calling numbered parts
(URScript defaults to 2,000); ``--speed``: mm/s of the air moves (approach, retract, link;
default: the CSV's ``feed_mm_s``). The files written are printed, the main program first.

Bad input - a missing or malformed CSV, NaN, an axis that is not a unit vector, no cut rows, an
unknown format - is one line ``deburr-lab: error: TOOLPATH.csv: ...`` and exit code 2, and no file
is written.
"""
from __future__ import annotations

import argparse
import math

from deburr_lab.errors import DataError
from deburr_lab.robot.export import FORMATS, MIN_LINES, export_program
from deburr_lab.robot.export.frames import parse_pose
from deburr_lab.robot.path import read_toolpath_csv

__all__ = ["add_parser", "run", "NAME"]

NAME = "export"


def _pose_type(option, allow):
    def parse(text):
        try:
            return parse_pose(text, option, allow)
        except DataError as err:
            raise argparse.ArgumentTypeError(err.message) from None

    return parse


def _max_lines(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--max-lines must be an integer, got {text!r}") from None
    if value < MIN_LINES:
        raise argparse.ArgumentTypeError(f"--max-lines must be at least {MIN_LINES}, got {text!r}")
    return value


def _speed(text):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--speed must be a number of mm/s, got {text!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"--speed must be a finite number > 0 mm/s, got {text!r}")
    return value


def add_parser(subparsers):
    """Register ``export`` on an argparse subparsers object; returns the parser."""
    p = subparsers.add_parser(NAME, help="a tool-path CSV -> KUKA KRL, ABB RAPID, URScript or "
                                         "5-axis G-code program")
    p.add_argument("input", metavar="TOOLPATH.csv")
    p.add_argument("--format", required=True, metavar="krl|rapid|urscript|gcode",
                   help="KUKA .src (LIN, E6POS), ABB .mod (MoveL, quaternions), URScript "
                        "(movel, m + rotation vectors), SINUMERIK 840D G-code (TRAORI, A3 B3 C3)")
    p.add_argument("--out", required=True, metavar="FILE", help="main program file")
    p.add_argument("--base", type=_pose_type("--base", (6,)), default=None,
                   metavar="X,Y,Z,A,B,C", help="the part frame in the robot's base frame "
                                               "(mm, deg, A,B,C intrinsic Z-Y'-X''); default 0")
    p.add_argument("--tool", type=_pose_type("--tool", (3, 6)), default=None,
                   metavar="X,Y,Z[,A,B,C]", help="the TCP in the flange frame (mm, deg); "
                                                 "default 0")
    p.add_argument("--max-lines", type=_max_lines, default=None, metavar="N",
                   help="split longer programs into a main program calling numbered parts "
                        "(default: never; URScript 2000)")
    p.add_argument("--speed", type=_speed, default=None, metavar="MM_S",
                   help="speed of approach, retract and link moves, mm/s (default: the CSV's "
                        "feed_mm_s)")
    return p


def run(args):
    """Read, validate and export; returns the exit code (errors raise DataError)."""
    fmt = str(args.format).strip().lower()
    if fmt not in FORMATS:
        raise DataError(args.input, f"unknown --format {args.format!r}; use one of "
                                    f"{', '.join(sorted(FORMATS))}")
    path = read_toolpath_csv(args.input)
    try:
        files = export_program(path, fmt, args.out, base=args.base, tool=args.tool,
                               max_lines=args.max_lines, speed=args.speed, source=str(args.input))
    except DataError as err:
        raise DataError(args.input, err.message) from None
    for f in files:
        print(f)
    return 0
