"""``deburr-lab scan IN (--model M | --plan PLAN) (--json OUT.json | --npz OUT.npz)``: a whole scan."""
from __future__ import annotations

from deburr_lab.cli import summaries
from deburr_lab.cli.options import (
    add_fit_options,
    add_quiet_option,
    add_read_options,
    fit_kwargs,
    json_bytes,
    plan_of,
    read_kwargs,
    reporter,
)
from deburr_lab.engine.arrays import results_to_arrays
from deburr_lab.engine.fast import FAST_MODELS, scan_arrays_and_failures
from deburr_lab.engine.profile import check_model_name, process_scan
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

def _scan_results(args, rep):

    check_model_name(args.model, args.input)
    scan = read_scan(args.input, **read_kwargs(args))
    if len(scan) == 0:
        raise DataError(args.input, "the scan has no profiles")
    results = list(process_scan(scan, rng=args.seed, source=args.input, progress=rep,
                                **fit_kwargs(args)))
    if not any(hasattr(r, "burrs") for r in results):
        reasons = sorted({r.message for r in results})
        raise DataError(args.input, f"no profile could be processed ({'; '.join(reasons[:3])})")
    return scan, results

def run(args):
    rep = reporter(args)
    plan = plan_of(args)
    if plan is not None:

        scan = read_scan(args.input, **read_kwargs(args))
        if len(scan) == 0:
            raise DataError(args.input, "the scan has no profiles")
        result = fit_scan_with_plan(scan, plan, rng=args.seed, progress=rep)
        if not any(r.ok for p in result.profiles for r in p.regions):
            raise DataError(args.input, "no region of any profile could be fitted")
        if args.json_out:
            write_atomic(args.json_out, json_bytes(result.to_json_dict()))
        else:
            arrays = result.arrays()
            write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
        rep.finish(summaries.of_plan(result, rep.elapsed()))
        return 0
    if args.npz_out and _fast_model(args.model):
        arrays = _fast_scan_arrays(args)
        write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
        rep.finish(summaries.of_arrays(arrays, rep.elapsed()))
        return 0
    scan, results = _scan_results(args, rep)
    if args.json_out:
        profiles = [{"profile": int(pid), **r.to_json_dict()} for pid, r in zip(scan.ids, results)]
        write_atomic(args.json_out, json_bytes({"profiles": profiles}))
        rep.finish(summaries.of_profile_dicts(profiles, rep.elapsed()))
    else:
        arrays = results_to_arrays(scan, results)
        write_atomic(args.npz_out, lambda fh: write_npz_to(fh, arrays))
        rep.finish(summaries.of_arrays(arrays, rep.elapsed()))
    return 0

def _fast_model(model):

    return str(model).lower() in FAST_MODELS

def _fast_scan_arrays(args):
    """``scan --npz`` for the compiled families: :func:`deburr_lab.fastscan.scan_arrays` (the
    same arrays as :func:`results_to_arrays` of the pipeline's results, without the per-profile
    objects and the cutter path, which the NPZ does not carry)."""

    name = check_model_name(args.model, args.input)
    scan = read_scan(args.input, **read_kwargs(args))
    if len(scan) == 0:
        raise DataError(args.input, "the scan has no profiles")
    arrays, messages = scan_arrays_and_failures(scan, name, eps=args.eps, sensor=args.sensor,
                             threshold=args.threshold, rng=args.seed, source=args.input)
    if len(messages) == len(scan):
        reasons = sorted(set(messages))
        raise DataError(args.input, f"no profile could be processed ({'; '.join(reasons[:3])})")
    return arrays
