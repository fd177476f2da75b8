"""``deburr-lab scan IN (--model M | --plan PLAN) (--json OUT.json | --npz OUT.npz)``: a whole scan.

Profiles that get no model are named in the output (NPZ ``reason``, JSON ``error``) and counted in
one warning line on stderr; more than half of them make the exit code 1 (the output is written);
all of them are an error (exit 2, no output).
"""
from __future__ import annotations

import sys

import deburr_lab.cli.summaries as summaries
from deburr_lab.cli.options import (
    EXIT_SOME_FAILED,
    PROG,
    add_fit_options,
    add_quiet_option,
    add_read_options,
    fit_kwargs,
    plan_of,
    read_kwargs,
    reporter,
)
from deburr_lab.engine.options import check_model_name
from deburr_lab.engine.profile import run_scan
from deburr_lab.engine.serialize import failure_summary, fallback_summary, scan_json_bytes
from deburr_lab.errors import DataError
from deburr_lab.io.atomic import write_atomic, write_npz_to
from deburr_lab.io.formats import read_scan
from deburr_lab.plan.fit import fit_scan_with_plan

def add_parser(sub):
    p = sub.add_parser("scan", help="a scan (long CSV profile,x,z / NPZ / SICK JSON) -> JSON or NPZ")
    p.add_argument("input", metavar="IN")
    add_fit_options(p)
    out = p.add_mutually_exclusive_group(required=True)
    out.add_argument("--json", metavar="OUT.json", dest="json_out")
    out.add_argument("--npz", metavar="OUT.npz", dest="npz_out")
    add_read_options(p)
    add_quiet_option(p)
    return p


def _read(args):
    scan = read_scan(args.input, **read_kwargs(args))
    if len(scan) == 0:
        raise DataError(args.input, "the scan has no profiles")
    return scan


def run(args):
    rep = reporter(args)
    plan = plan_of(args)
    if plan is not None:
        scan = _read(args)
        result = fit_scan_with_plan(scan, plan, rng=args.seed, progress=rep)
        if not any(r.ok for p in result.profiles for r in p.regions):
            raise DataError(args.input, "no region of any profile could be fitted")
        if args.json_out:
            write_atomic(args.json_out, result.to_json_bytes())
        else:
            arrays = result.arrays()
            write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
        rep.finish(summaries.of_plan(result, rep.elapsed()))
        return 0
    name = check_model_name(args.model, args.input)
    scan = _read(args)
    # progress where the time goes: the fits (NPZ), or the per-profile JSON with its cutter
    # paths (the engine's batch fits are a small part of it)
    result = run_scan(scan, rng=args.seed, source=args.input,
                      progress=False if args.json_out else rep,
                      **{**fit_kwargs(args), "model": name})
    reasons = [why for _, why in result.failures()]
    if len(reasons) == len(result):
        raise DataError(args.input, f"no profile could be processed "
                                    f"({'; '.join(sorted(set(reasons))[:3])})")
    arrays = result.arrays()
    if args.json_out:
        write_atomic(args.json_out, scan_json_bytes(result, progress=rep))
    else:
        write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
    if reasons:
        # (not silenced by --quiet: a profile without a model is a finding, not progress)
        print(f"{PROG}: warning: {failure_summary(result)}", file=sys.stderr)
    stand_in = fallback_summary(result)
    if stand_in:
        print(f"{PROG}: warning: {stand_in}", file=sys.stderr)
    rep.finish(summaries.of_arrays(arrays, rep.elapsed()))
    if 2 * len(reasons) > len(result):
        return EXIT_SOME_FAILED
    return 0
