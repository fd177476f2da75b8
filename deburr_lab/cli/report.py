"""``deburr-lab report IN --plan PLAN --out DIR``: the burr report folder (figures, CSV, HTML)."""
from __future__ import annotations

import shlex

import deburr_lab.cli.summaries as summaries
from deburr_lab.cli.options import (
    add_quiet_option,
    add_read_options,
    read_kwargs,
    reporter,
    seed_option,
)
from deburr_lab.io.formats import read_scan
from deburr_lab.plan.regions import load_plan
from deburr_lab.report import make_report


def add_parser(sub):
    p = sub.add_parser("report", help="a scan + region plan -> burr report folder (figures, "
                                      "CSV, HTML)")
    p.add_argument("input", metavar="IN")
    p.add_argument("--plan", required=True, metavar="PLAN", help="region plan (YAML/JSON)")
    p.add_argument("--out", required=True, metavar="DIR", help="report folder (created)")
    p.add_argument("--seed", type=seed_option, default=0, metavar="N", help="RANSAC seed (default 0)")
    p.add_argument("--no-3d", action="store_true", help="skip the pyvista render scan3d.png")
    p.add_argument("--no-json", action="store_true", help="skip result.json (the scan --json "
                                                          "document)")
    add_read_options(p)
    add_quiet_option(p)
    return p

def command_line(args):
    """The command as the user gave it, rebuilt from ``args`` (the report's provenance): the
    arguments in their canonical order, options at their values."""
    parts = ["deburr-lab", "report", str(args.input), "--plan", str(args.plan), "--out",
             str(args.out), "--seed", str(args.seed)]
    parts += ["--no-3d"] * bool(args.no_3d) + ["--no-json"] * bool(args.no_json)
    for name in ("units", "layout", "x_pitch", "x_offset"):
        value = getattr(args, name, None)
        if value is not None:
            parts += [f"--{name.replace('_', '-')}", str(value)]
    return shlex.join(parts)


def run(args):

    rep = reporter(args)
    plan = load_plan(args.plan)
    scan = read_scan(args.input, **read_kwargs(args))
    report = make_report(scan, plan, args.out, rng=args.seed, render3d=not args.no_3d,
                         write_json=not args.no_json, progress=rep, command=command_line(args))
    print(report.html)
    rep.finish(summaries.of_plan(report.result, rep.elapsed()))
    return 0
