"""``deburr-lab batch INPUTS... --out DIR (--model M | --plan PLAN | --reference REF)
[--scheduler ADDRESS] [--workers N]``: many scans on Dask (issue 16 req 1).

Each input goes through the same command as by hand, into ``DIR/<input stem>/``: ``scan`` with
``--model`` (``result.json``, or ``result.npz`` with ``--result npz``, and a summary page
``report.html``), ``report`` with ``--plan`` (its report folder), ``inspect`` with
``--reference`` (once the ``deburr_lab.inspect`` command is installed; until then ``--reference``
is exit 2 with a message saying so). ``DIR/summary.csv`` / ``summary.parquet`` have one row per
input, ``DIR/index.html`` links every scan's page. Exit 0 when every scan succeeded, 1 when some
failed (stderr names them), 2 for bad arguments.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from deburr_lab.batch import INPROCESS, ScanTask, expand_inputs, run_batch, write_scan_page
import deburr_lab.cli.inspect as inspect
import deburr_lab.cli.report as report
import deburr_lab.cli.scan as scan
from deburr_lab.cli.options import (
    EXIT_SOME_FAILED,
    PROG,
    Parser,
    UsageError,
    add_fit_options,
    add_quiet_option,
    add_read_options,
    plan_of,
    reporter,
)
from deburr_lab.engine.profile import check_model_name
from deburr_lab.errors import DataError
from deburr_lab.io.formats import SUFFIXES

#: Commands a batch runs per scan.
TASK_COMMANDS = {"scan": scan, "report": report, "inspect": inspect}


def _workers(text):
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"--workers must be a positive integer, got {text!r}")
    return value


def add_parser(sub):
    p = sub.add_parser("batch", help="many scans (files, folders, glob patterns) on Dask -> one "
                                     "folder per scan, summary.csv/.parquet, index.html")
    p.add_argument("inputs", nargs="+", metavar="INPUTS",
                   help="scan files, folders of scans, or glob patterns (quote them)")
    p.add_argument("--out", required=True, metavar="DIR", help="batch folder (created; a batch "
                   "started again skips the scans whose folders are complete and verified)")
    add_fit_options(p)
    p.add_argument("--reference", default=None, metavar="REF",
                   help="inspect each scan against this CAD model or golden scan (the inspect "
                        "command)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="tcp://HOST:PORT of a running Dask scheduler (default: a local cluster "
                        "on this machine's cores; 'inprocess': no Dask, one scan after another)")
    p.add_argument("--workers", type=_workers, default=None, metavar="N",
                   help="worker processes of the local cluster (default: one per core)")
    p.add_argument("--result", choices=("json", "npz"), default="json",
                   help="with --model: each scan's result file, result.json (default) or "
                        "result.npz")
    p.add_argument("--no-3d", action="store_true", help="with --plan: skip the 3D render of "
                                                        "each report")
    p.add_argument("--force", action="store_true",
                   help="rerun every scan, even those whose folders verify")
    add_read_options(p)
    add_quiet_option(p)
    return p


def run_command(command, argv):
    """Run one command from its arguments (what a batch task does in a worker)."""
    return TASK_COMMANDS[command].run(_parse(command, argv))


def _parse(command, argv):
    parser = Parser(prog=PROG)
    sub = parser.add_subparsers(dest="command", parser_class=Parser)
    TASK_COMMANDS[command].add_parser(sub)
    return parser.parse_args([command, *argv])


def _read_argv(args):
    argv = []
    for option, dest in (("--units", "units"), ("--layout", "layout"),
                         ("--x-pitch", "x_pitch"), ("--x-offset", "x_offset")):
        value = getattr(args, dest)
        if value is not None:
            argv.append(f"{option}={value!r}" if isinstance(value, float) else f"{option}={value}")
    return argv


def _scan_argv(args):
    argv = ["--model", str(args.model), f"--eps={args.eps!r}" if args.eps != "auto" else
            "--eps=auto", f"--threshold={args.threshold!r}" if args.threshold is not None else
            "--threshold=auto", f"--tool-radius={args.tool_radius!r}", f"--seed={args.seed}"]
    if args.sensor is not None:
        argv.append(f"--sensor={args.sensor[0]!r},{args.sensor[1]!r}")
    name = f"result.{args.result}"
    argv += [f"--{args.result}", f"{{out}}/{name}"]
    return argv


def _command_of(args):
    """(command, argv template without the input, files the output depends on, page)."""
    chosen = [o for o, v in (("--model", args.model), ("--plan", args.plan),
                             ("--reference", args.reference)) if v is not None]
    if len(chosen) != 1:
        raise DataError(None, "give exactly one of --model, --plan or --reference"
                              + (f" (got {', '.join(chosen)})" if chosen else ""))
    common = _read_argv(args) + ["--quiet"]
    if args.reference is not None:
        return ("inspect", ["--reference", args.reference, "--out", "{out}",
                            f"--seed={args.seed}", *common], (args.reference,), None)
    if args.plan is not None:
        plan_of(args)      # the plan loads, and no per-region option is given beside it
        argv = ["--plan", args.plan, "--out", "{out}", f"--seed={args.seed}", *common]
        if args.no_3d:
            argv.append("--no-3d")
        return "report", argv, (args.plan,), None
    check_model_name(args.model)
    return "scan", _scan_argv(args) + common, (), write_scan_page


def run(args):
    rep = reporter(args)
    command, argv, depends, page = _command_of(args)
    inputs = expand_inputs(args.inputs, tuple(SUFFIXES))
    try:
        _parse(command, [inputs[0], *argv])
    except UsageError as err:      # options this command does not take
        raise DataError(None, f"{command}: {err}") from None
    tasks = [ScanTask(input=path, name=_stem(path), command=command, argv=(path, *argv),
                      runner=run_command, depends=depends, page=page) for path in inputs]
    if args.scheduler is not None and args.scheduler != INPROCESS and \
            "://" not in args.scheduler:
        raise DataError(None, f"--scheduler must be an address such as tcp://HOST:8786 (or "
                              f"'{INPROCESS}'), got {args.scheduler!r}")
    if args.scheduler == INPROCESS and args.workers is not None:
        raise DataError(None, f"--workers does not apply with --scheduler {INPROCESS}")
    result = run_batch(tasks, args.out, scheduler=args.scheduler, workers=args.workers,
                       progress=rep, resume=not args.force)
    for row in result.failed:
        print(f"{PROG} batch: failed: {row['error']}", file=sys.stderr)
    rep.finish(_batch_line(result.rows, rep.elapsed()))
    return EXIT_SOME_FAILED if result.failed else 0


def _stem(path):
    return Path(path).stem


def _batch_line(rows, seconds):
    done = [r for r in rows if r["status"] != "failed"]
    skipped = sum(r["status"] == "skipped" for r in rows)
    total = {k: sum(int(r[k] or 0) for r in done) for k in ("n_profiles", "n_fitted", "n_burrs")}
    heights = [r["max_height_mm"] for r in done if r["max_height_mm"] is not None
               and r["max_height_mm"] == r["max_height_mm"]]
    line = (f"{len(rows)} scans: {len(done)} done" + (f" ({skipped} skipped)" if skipped else "")
            + f", {len(rows) - len(done)} failed; {total['n_profiles']} profiles, "
            f"{total['n_fitted']} fitted, {total['n_burrs']} burrs")
    if heights:
        line += f", max {max(heights):.2f} mm"
    return line + f", {seconds:.1f} s"
