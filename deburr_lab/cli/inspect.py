"""``deburr-lab inspect``: a scan against a CAD model or a golden part (issue 14).

::

    deburr-lab inspect SCAN --reference REF --out DIR [--units mm|m|inch|um] [--ref-units ...]
                       [--scan-axis x|y] [--init auto|identity|T.json] [--max-distance MM]
                       [--eps MM|auto] [--plan PLAN] [--roi XMIN,XMAX,YMIN,YMAX] [--seed N]
                       [--bin-width MM] [--nominal surface|section]
                       [--placement flank|across|end] [--tool-radius MM] [--step MM]
                       [--max-tilt-rate DEG_MM] [--lead-radius MM] [--clearance MM]
                       [--max-depth MM] [--feed MM_S] [--feed-min MM_S] [--gouge-tol MM]

Writes ``registration.json``, ``points.npz``, ``burrs.csv``, ``toolpath.csv`` (issue 15: the
robot path over every burr, checked against the reference; ``toolpath.json`` its numbers) and
``report.html`` (+ PNGs, the 3D path scene) into DIR, all or nothing. A registration that does not hold is exit 2 with one line of numbers and
nothing written (:class:`~deburr_lab.inspect.registration.RegistrationError`).
"""
import argparse
import json
import math
from pathlib import Path

import numpy as np

from deburr_lab.cli.options import add_path_options, add_quiet_option, path_config, reporter
from deburr_lab.errors import DataError
from deburr_lab.inspect.outputs import write_outputs
from deburr_lab.inspect.pipeline import NOMINALS, inspect
from deburr_lab.inspect.reference import load_reference
from deburr_lab.inspect.scanpoints import read_scan_points
from deburr_lab.inspect.segment import parse_roi
from deburr_lab.inspect.toolpath import plan_toolpath
from deburr_lab.plan.regions import load_plan
from deburr_lab.progress import Summary

__all__ = ["add_parser", "run"]

UNITS = ("mm", "m", "inch", "um")


def _positive(option, auto=False):
    def parse(text):
        if auto and text.strip().lower() == "auto":
            return "auto"
        try:
            v = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{option} must be a number of mm"
                                             + (" or 'auto'" if auto else "")
                                             + f", got {text!r}") from None
        if not (np.isfinite(v) and v > 0):
            raise argparse.ArgumentTypeError(f"{option} must be a finite number > 0, got {text!r}")
        return v
    return parse


def _seed(text):
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"--seed must be a non-negative integer, got {text!r}")
    return v


def add_parser(subparsers):
    """Add the ``inspect`` subcommand to an argparse ``subparsers`` object."""
    p = subparsers.add_parser("inspect", help="a scan against a CAD mesh or a golden scan: "
                                              "registration, deviation, 3D burrs, report")
    p.add_argument("input", metavar="SCAN", help="any scan read_scan reads (CSV, NPZ, SICK JSON, "
                                                 "PLY/PCD)")
    p.add_argument("--reference", required=True, metavar="REF",
                   help="CAD mesh (STL, PLY, OBJ, OFF, STEP) or a golden scan/cloud")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--units", choices=UNITS, default=None, help="units of SCAN")
    p.add_argument("--ref-units", choices=UNITS, default=None,
                   help="units of REF (STEP: the file's own)")
    p.add_argument("--scan-axis", choices=("x", "y"), default="y",
                   help="point clouds: the axis the sensor moved along (default y)")
    p.add_argument("--bin-width", type=_positive("--bin-width"), default=None, metavar="MM",
                   help="point clouds: width of the profile bins along the scan axis")
    p.add_argument("--init", default="auto", metavar="auto|identity|T.json",
                   help="start pose: coarse search (auto), identity (scan already in the "
                        "reference frame), or a JSON 4x4 (a registration.json works)")
    p.add_argument("--max-distance", type=_positive("--max-distance"), default=None,
                   metavar="MM", help="points farther from the reference are not matched "
                                      "(default 2 mm)")
    p.add_argument("--eps", type=_positive("--eps", auto=True), default="auto", metavar="MM|auto",
                   help="burr tolerance (default auto: 5 noise sigmas)")
    p.add_argument("--plan", default=None, metavar="PLAN",
                   help="region plan: per x-range region index and eps")
    p.add_argument("--roi", default=None, metavar="XMIN,XMAX,YMIN,YMAX",
                   help="golden-scan reference: the part, in the reference's frame (default: "
                        "automatic segmentation)")
    p.add_argument("--nominal", choices=NOMINALS, default="surface",
                   help="what each point is measured against: surface - the reference's surface "
                        "patches under each laser plane with a bounded offset and slope "
                        "(default); section - the paper's CAD section of each profile, one curve "
                        "model per segment chosen once per reference patch, fitted with bounded "
                        "parameters (a golden-scan reference keeps the local-plane query)")
    p.add_argument("--seed", type=_seed, default=0, metavar="N", help="RANSAC seed (default 0)")
    add_path_options(p)
    add_quiet_option(p)
    return p


def _init_of(text):
    if text in ("auto", "identity"):
        return text
    path = Path(text)
    if not path.is_file():
        raise DataError(text, "--init must be auto, identity or a JSON file with a 4x4 transform")
    try:
        doc = json.loads(path.read_text())
        T = np.asarray(doc["transform"] if isinstance(doc, dict) else doc, dtype=float)
    except (ValueError, KeyError, TypeError) as exc:
        raise DataError(text, f"not a 4x4 transform JSON ({type(exc).__name__}: {exc})") from None
    if T.shape != (4, 4) or not np.all(np.isfinite(T)) or \
            not np.allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-6):
        raise DataError(text, "the transform must be a finite rigid 4x4 matrix")
    return T


def run(args):
    """Run ``inspect``; returns the exit code (errors are raised as DeburrLabError)."""
    rep = reporter(args)
    roi = parse_roi(args.roi) if args.roi is not None else None
    init = _init_of(args.init)
    plan = None
    if args.plan is not None:
        plan = load_plan(args.plan)
    scan = read_scan_points(args.input, units=args.units, scan_axis=args.scan_axis,
                            bin_width=args.bin_width)
    try:
        ref = load_reference(args.reference, units=args.ref_units, roi=roi)
    except DataError as err:
        raise DataError(err.path or args.reference, err.message) from None
    result = inspect(scan, ref, init=init, max_distance=args.max_distance, eps=args.eps,
                     plan=plan, rng=args.seed, nominal=args.nominal)
    cutter, path_opts, gouge_tol = path_config(args)
    tp = plan_toolpath(result, cutter, path_opts, gouge_tol=gouge_tol)
    write_outputs(result, args.out, options=vars(args), toolpath=tp)
    print(Path(args.out) / "report.html")
    rep.finish(_summary(result, rep.elapsed()))
    return 0


def _summary(result, seconds):
    """Profiles of the scan, those with a point on the reference, 3D burrs, the highest."""
    profiles = np.asarray(result.scan.row)
    n_profiles = int(result.scan.shape[0]) if result.scan.grid else int(np.unique(profiles).size)
    n_matched = int(np.unique(profiles[result.matched]).size)
    heights = [float(b["max_height_mm"]) for b in result.burrs]
    return Summary(n_profiles, n_matched, len(heights), max(heights) if heights else math.nan,
                   seconds)
