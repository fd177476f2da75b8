"""Options shared by the commands (model, epsilon, threshold, sensor, cutter, seed, plan), the
parser whose usage errors become one line, and the exit codes.
"""
from __future__ import annotations

import argparse
import json

from deburr_lab.errors import DataError
from deburr_lab.plan.regions import load_plan

PROG = "deburr-lab"

EXIT_BAD_INPUT = 2

EXIT_INTERNAL = 1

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
