"""``deburr-lab profile IN.csv (--model M | --plan PLAN) --json OUT.json``: one profile."""
from __future__ import annotations

import deburr_lab.cli.summaries as summaries
from deburr_lab.cli.options import (
    add_fit_options,
    add_quiet_option,
    add_read_options,
    fit_kwargs,
    json_bytes,
    plan_of,
    reporter,
)
from deburr_lab.engine.profile import check_model_name, process_profile
from deburr_lab.errors import DataError
from deburr_lab.io.atomic import write_atomic
from deburr_lab.io.csv import read_profile_csv
from deburr_lab.plan.fit import fit_with_plan


def add_parser(sub):
    p = sub.add_parser("profile", help="one profile CSV (header x,z) -> JSON")
    p.add_argument("input", metavar="IN.csv")
    add_fit_options(p)
    p.add_argument("--json", required=True, metavar="OUT.json", dest="json_out")
    add_read_options(p, layouts=False)
    add_quiet_option(p)
    return p

def run(args):
    rep = reporter(args)
    plan = plan_of(args)
    if plan is not None:

        prof = read_profile_csv(args.input, units=args.units)
        result = fit_with_plan(prof.x, prof.z, prof.valid, plan, rng=args.seed)
        if not any(r.ok for r in result.regions):
            raise DataError(args.input, "no region could be fitted ("
                            + "; ".join(f"{r.name}: {r.summary['error']}" for r in result.regions)
                            + ")")
        doc = result.to_json_dict()
        write_atomic(args.json_out, json_bytes(doc))
        rep.finish(summaries.of_profile_dicts([doc], rep.elapsed()))
        return 0
    check_model_name(args.model, args.input)
    prof = read_profile_csv(args.input, units=args.units)
    result = process_profile(prof.x, prof.z, prof.valid, rng=args.seed, source=args.input,
                             profile_id=prof.id, **fit_kwargs(args))
    doc = result.to_json_dict()
    write_atomic(args.json_out, json_bytes(doc))
    rep.finish(summaries.of_profile_dicts([doc], rep.elapsed()))
    return 0
