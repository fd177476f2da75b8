"""Burr reports reproduced with the figures: a real SICK scan and the simulated bicycle fork.

Each function writes a whole report folder (:func:`deburr_lab.report.make_report`: figures, CSV
tables, ``report.html``) under ``out/<figure name>/`` and, at ``out/<figure name>.png``, the burr
map that sums the report up. The fits are seeded, so every file is byte-stable except the
processing time line of the HTML page and the VTK screenshot (``scan3d.png``), which is left out of
``make figures`` (the explorer notebook shows it).
"""
from pathlib import Path

from deburr_lab.figures import figure
from deburr_lab.io.formats import read_scan
from deburr_lab.io.scan import Scan
from deburr_lab.paths import data_file, figures_dir
from deburr_lab.plan.regions import load_plan
from deburr_lab.report import fig_burr_map, make_report
from deburr_lab.studies.fork import fork_case, scan_case

__all__ = ["fig90_report_stripgroove", "fig91_report_fork", "fork_scan"]

SEED = 20221


def _out(out):

    return Path(out) if out is not None else figures_dir()


def _report(scan, plan, out, name, title):

    out = _out(out)
    rep = make_report(scan, plan, out / name, rng=SEED, title=title, render3d=False,
                      write_json=False)
    summary = fig_burr_map(scan, rep.result, out / f"{name}.png", title)
    return [summary, *rep.files]


@figure("fig90_report_stripgroove", paper=None, notebook="07-scan-explorer.py")
def fig90_report_stripgroove(out=None):
    """Burr report of the real SICK StripGroove scan with the three-region plan
    ``data/plans/stripgroove.yaml`` (left face, groove floor, right face)."""

    scan = read_scan(data_file("sick", "StripGroove_image_9.json"))
    plan = load_plan(data_file("plans", "stripgroove.yaml"))
    return _report(scan, plan, out, "fig90_report_stripgroove",
                   "Burr report: SICK StripGroove (real scan)")


def fork_scan(step=1.0, rng=SEED):
    """The fork case scanned: an :class:`deburr_lab.io.Scan` with one profile per section.

    Built from :func:`deburr_lab.fork.fork_case` and :func:`deburr_lab.fork.scan_case`; ``y`` is
    the section's arc length along the parting line (mm). Returns ``(scan, case)``.
    """
    import numpy as np


    case = fork_case(step=step)
    x, z, valid, _ = scan_case(case, rng=rng)
    n, m = x.shape
    scan = Scan(x=x, z=z, valid=valid, y=np.asarray(case.s, dtype=float), ids=np.arange(n),
                counts=np.full(n, m), source="fork (simulated LJ-X8080 scan)",
                meta={"reader": "sensor", "units": "mm", "case": "deburr_lab.fork.fork_case"})
    return scan, case


@figure("fig91_report_fork", paper=None, notebook="07-scan-explorer.py")
def fig91_report_fork(out=None):
    """Burr report of the simulated bicycle-fork scan (the paper's case study, Sec. 3) with the
    plan ``data/plans/fork.yaml`` (flanks poly3, parting-line crest poly4)."""

    scan, _ = fork_scan()
    plan = load_plan(data_file("plans", "fork.yaml"))
    return _report(scan, plan, out, "fig91_report_fork",
                   "Burr report: bicycle fork (simulated scan, flash on the parting line)")
