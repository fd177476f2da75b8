"""Options shared by the commands (model, epsilon, threshold, sensor, cutter, seed, plan; how to
read the input: units, CSV layout, x pitch; --quiet; the tool-path options of deburr_lab.robot),
the checks on output paths, the parser whose usage errors become one line, and the exit codes.
"""
from __future__ import annotations

import argparse
import json
import math
import os
from pathlib import Path

from deburr_lab.errors import DataError
from deburr_lab.io.formats import CSV_LAYOUTS
from deburr_lab.io.units import UNITS
from deburr_lab.plan.regions import load_plan
from deburr_lab.progress import Reporter
from deburr_lab.robot.build import PathOptions
from deburr_lab.robot.collision import GOUGE_TOL
from deburr_lab.robot.tool import PLACEMENTS, Cutter

PROG = "deburr-lab"

EXIT_BAD_INPUT = 2

EXIT_INTERNAL = 1

#: Exit code of a run that finished but not for every input (a batch with failed scans).
EXIT_SOME_FAILED = 1

class UsageError(Exception):
    """A command-line mistake (argparse's or ours): printed as one line, exit 2."""

class Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) that we turn into exit code 2."""

    def error(self, message):
        raise UsageError(" ".join(str(message).split()))

def sensor_option(text):
    parts = text.split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        x, z = (float(p) for p in parts)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--sensor must be two numbers X,Z in mm, got {text!r}") from None
    if not all(map(_finite, (x, z))):
        raise argparse.ArgumentTypeError(f"--sensor must be finite, got {text!r}")
    return (x, z)

def _finite(v):
    return v == v and v not in (float("inf"), float("-inf"))

_NO_AUTO = object()

def mm_option(option, *, zero_ok=False, auto=_NO_AUTO):
    """An argparse type for a length in mm (finite, > 0 or >= 0), optionally also the word 'auto'."""
    words = "a number of mm" + ("" if auto is _NO_AUTO else " or 'auto'")
    bound = ">= 0" if zero_ok else "> 0 mm"

    def parse(text):
        if auto is not _NO_AUTO and text.strip().lower() == "auto":
            return auto
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be {words}, got {text!r}") from None
        if not (_finite(value) and (value >= 0 if zero_ok else value > 0)):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number {bound}, got {text!r}")
        return value

    return parse

eps_option = mm_option("--eps", zero_ok=True, auto="auto")

threshold_option = mm_option("--threshold", auto=None)

radius_option = mm_option("--tool-radius")

def seed_option(text):
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}")
    return value

def add_fit_options(p):
    """Options shared by every subcommand that fits profiles."""
    p.add_argument("--model", default=None, metavar="MODEL",
                   help="line, poly1..poly6 (poly4: the paper's example), circle, ellipse, "
                        "superellipse, corner, or auto (model selection per profile)")
    p.add_argument("--eps", type=eps_option, default="auto", metavar="MM|auto",
                   help="allowable boundary error in mm, or auto: 3 x max(1.4826 MAD of the inlier "
                        "residuals, 1 um sensor precision) (default auto)")
    p.add_argument("--sensor", type=sensor_option, default=None, metavar="X,Z",
                   help="sensor position in profile coordinates, mm (write --sensor=X,Z for "
                        "negative X); default above the profile")
    p.add_argument("--threshold", type=threshold_option, default=None, metavar="MM|auto",
                   help="RANSAC inlier distance in mm, or auto: 3 robust noise sigmas, widened when "
                        "the first fit keeps < 35 %% of the points (default auto)")
    p.add_argument("--tool-radius", type=radius_option, default=3.0, metavar="MM",
                   help="cutter radius in mm (default 3: a 6 mm end mill)")
    p.add_argument("--seed", type=seed_option, default=0, metavar="N", help="RANSAC seed (default 0)")
    p.add_argument("--plan", default=None, metavar="PLAN",
                   help="region plan (YAML/JSON): fit each region with its own model, eps, "
                        "sensor and cutter; replaces --model, --eps, --sensor, --tool-radius")

def plan_of(args):
    """The ``--plan`` file loaded, or None; checks --plan / --model are not both or neither given."""

    if args.plan is None:
        if args.model is None:
            raise DataError(None, "one of --model or --plan is required")
        return None
    given = [opt for opt, on in (("--model", args.model is not None), ("--eps", args.eps != "auto"),
                                 ("--sensor", args.sensor is not None),
                                 ("--threshold", args.threshold is not None),
                                 ("--tool-radius", args.tool_radius != 3.0)) if on]
    if given:
        raise DataError(args.plan, f"{', '.join(given)} cannot be combined with --plan (the plan sets "
                          "these per region)")

    return load_plan(args.plan)

def fit_kwargs(args):
    return dict(model=args.model, eps=args.eps, sensor=args.sensor, tool_radius=args.tool_radius,
                threshold=args.threshold)

def json_bytes(obj):
    return (json.dumps(obj, allow_nan=False, separators=(",", ":")) + "\n").encode("ascii")


# --- tool-path options (deburr_lab.robot), shared by the commands that write a tool path ---

def _positive_option(option, allow_none=False):
    def parse(text):
        if allow_none and text.strip().lower() == "none":
            return None
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number, got {text!r}") from None
        if not (math.isfinite(value) and value > 0):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number > 0, got {text!r}")
        return value

    return parse


def add_path_options(parser):
    """The path options of issue 15 requirement 2, for a command that writes ``toolpath.csv``
    (``inspect``): ``--placement``, ``--tool-radius``, ``--step``, ``--max-tilt-rate``,
    ``--lead-radius``, ``--clearance``, ``--max-depth``, ``--feed``, ``--feed-min``,
    ``--gouge-tol``; defaults from :class:`~deburr_lab.robot.tool.Cutter`,
    :class:`~deburr_lab.robot.build.PathOptions` and :data:`~deburr_lab.robot.collision.GOUGE_TOL`.
    """
    opts, tool = PathOptions(), Cutter()
    g = parser.add_argument_group("tool path (issue 15)")
    g.add_argument("--placement", choices=PLACEMENTS, default=tool.placement,
                   help="Fig. 7: flank (axis along the path, centre r along the normal), across "
                        "(its in-plane variant: axis across the travel) or end (axis along the "
                        f"normal); default {tool.placement}")
    g.add_argument("--tool-radius", type=_positive_option("--tool-radius"), default=tool.radius,
                   metavar="MM", help=f"cutter radius (default {tool.radius:g})")
    for name, unit, what in (("step", "MM", "contact spacing along a burr"),
                             ("max-tilt-rate", "DEG_MM", "largest turn of the tool axis per mm "
                                                         "('none': no smoothing)"),
                             ("lead-radius", "MM", "lead-in/out arc radius"),
                             ("clearance", "MM", "approach/retract height above the lead arcs"),
                             ("max-depth", "MM", "depth of cut per pass ('none': one pass)"),
                             ("feed", "MM_S", "fastest feed (small removal areas)"),
                             ("feed-min", "MM_S", "feed at the largest removal area")):
        field = name.replace("-", "_")
        default = getattr(opts, field)
        g.add_argument(f"--{name}", type=_positive_option(f"--{name}", allow_none=field in
                                                          ("max_tilt_rate", "max_depth")),
                       default=default, metavar=unit, help=f"{what} (default {default})")
    g.add_argument("--gouge-tol", type=_positive_option("--gouge-tol"), default=GOUGE_TOL,
                   metavar="MM", help=f"largest penetration into the reference (default {GOUGE_TOL})")
    return g


def path_config(args):
    """``(Cutter, PathOptions, gouge_tol)`` from the options of :func:`add_path_options`."""
    cutter = Cutter(radius=args.tool_radius, shank_radius=args.tool_radius,
                    placement=args.placement)
    opts = PathOptions(step=args.step, max_tilt_rate=args.max_tilt_rate,
                       lead_radius=args.lead_radius, clearance=args.clearance,
                       max_depth=args.max_depth, feed=args.feed, feed_min=args.feed_min)
    return cutter, opts, args.gouge_tol


def add_read_options(p, layouts=True):
    """How to read the input scan: ``--units`` (every command), ``--layout``, ``--x-pitch``,
    ``--x-offset`` (CSV scans; ``layouts=False`` for one-profile commands)."""
    p.add_argument("--units", choices=tuple(UNITS), default=None,
                   help="units of the input file (default: mm; files that look like metres or "
                        "micrometres are refused until this is given)")
    if not layouts:
        return
    p.add_argument("--layout", choices=CSV_LAYOUTS, default=None,
                   help="CSV layout when the first line cannot tell: xz (header x,z: one "
                        "profile), long (header profile,x,z), rows (one row per profile, "
                        "Keyence LJ-X / Gocator exports; default: from the file)")
    p.add_argument("--x-pitch", type=mm_option("--x-pitch"), default=None, metavar="MM",
                   help="rows layout without a header of x positions: spacing of the points "
                        "along the laser line (file units)")
    p.add_argument("--x-offset", type=_float_option("--x-offset"), default=None, metavar="MM",
                   help="with --x-pitch: x of the first point (default 0)")


def _float_option(option):
    def parse(text):
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number, got {text!r}") from None
        if not _finite(value):
            raise argparse.ArgumentTypeError(f"{option} must be finite, got {text!r}")
        return value

    return parse


def read_kwargs(args):
    """Keyword arguments of :func:`deburr_lab.io.read_scan` from the read options."""
    kw = {"units": getattr(args, "units", None), "layout": getattr(args, "layout", None)}
    if getattr(args, "x_pitch", None) is not None:
        kw["x_pitch"] = args.x_pitch
        kw["x_offset"] = args.x_offset if args.x_offset is not None else 0.0
    elif getattr(args, "x_offset", None) is not None:
        raise DataError(None, "--x-offset needs --x-pitch")
    return kw


def add_quiet_option(p):
    p.add_argument("--quiet", "-q", action="store_true",
                   help="no progress and no summary line on stderr (errors are still printed)")


def reporter(args):
    """The :class:`deburr_lab.progress.Reporter` of a command (``--quiet``)."""
    return Reporter.from_args(args)


#: Output options by argparse dest; :func:`output_kinds` tells files from folders.
OUTPUT_DESTS = ("json_out", "npz_out", "out")


def output_kinds(p):
    """``{dest: (option, "file" or "folder")}`` of a command parser's output options (an
    option whose metavar is ``DIR`` is a folder: ``report --out DIR``, ``export --out FILE``)."""
    return {a.dest: (a.option_strings[0], "folder" if a.metavar == "DIR" else "file")
            for a in p._actions if a.dest in OUTPUT_DESTS and a.option_strings}


def check_outputs(args, kinds):
    """DataError naming the OUTPUT when an output path cannot be what its option needs.

    ``kinds`` is :func:`output_kinds` of the command's parser. A file output must not be a
    folder, nor the input, and its folder must exist and be writable; a folder output must not
    be an existing file. Checked before any work is done."""
    inputs = [Path(p).resolve() for p in _inputs(args)]
    for dest, (option, kind) in kinds.items():
        value = getattr(args, dest, None)
        if value is None:
            continue
        path = Path(value)
        if path.resolve() in inputs:
            raise DataError(value, f"{option} would overwrite the input; raw data is never "
                                   "modified, choose another name")
        if kind == "file":
            _check_output_file(value, path, option)
        elif path.exists() and not path.is_dir():
            raise DataError(value, f"{option} must be a folder, and this exists as a file")
        else:
            _check_writable(value, _existing_parent(path), option)


def _inputs(args):
    found = []
    for name in ("input", "inputs"):
        value = getattr(args, name, None)
        if isinstance(value, (list, tuple)):
            found += [v for v in value if isinstance(v, (str, os.PathLike))]
        elif isinstance(value, (str, os.PathLike)):
            found.append(value)
    return found


def _check_output_file(value, path, option):
    if path.is_dir():
        raise DataError(value, f"is a folder; {option} needs a file name")
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.exists():
        raise DataError(value, f"output folder {str(folder)!r} does not exist")
    if not folder.is_dir():
        raise DataError(value, f"{str(folder)!r} is a file, not a folder")
    _check_writable(value, folder, option)


def _existing_parent(path):
    path = path.absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def _check_writable(value, folder, option):
    if folder.is_dir() and not os.access(folder, os.W_OK | os.X_OK):
        raise DataError(value, f"cannot write {option} here: no permission to write in folder "
                               f"{str(folder)!r}")
    if folder.exists() and not folder.is_dir():
        raise DataError(value, f"{str(folder)!r} is a file, not a folder")
