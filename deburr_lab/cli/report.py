"""``deburr-lab report IN --plan PLAN --out DIR``: the burr report folder (figures, CSV, HTML)."""
from __future__ import annotations

from deburr_lab.cli.options import seed_option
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
    return p

def run(args):

    plan = load_plan(args.plan)
    report = make_report(args.input, plan, args.out, rng=args.seed, render3d=not args.no_3d,
                         write_json=not args.no_json)
    print(report.html)
    return 0
