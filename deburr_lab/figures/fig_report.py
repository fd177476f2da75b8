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
from deburr_lab.viz.style import PRINT_DPI

__all__ = ["fig90_report_stripgroove", "fig91_report_fork", "fork_scan"]

SEED = 20221


def _out(out):

    return Path(out) if out is not None else figures_dir()


def _report(scan, plan, out, name, title, stride=1):

    out = _out(out)
    if stride > 1:       # the image tests' smaller variant: every stride-th profile
        scan = scan.every(stride)
    rep = make_report(scan, plan, out / name, rng=SEED, title=title, render3d=False,
                      write_json=False)
    summary = fig_burr_map(scan, rep.result, out / f"{name}.png", title, dpi=PRINT_DPI)
    return [summary, *rep.files]


@figure("fig90_report_stripgroove", test_params={"stride": 10}, paper=None, notebook="07-scan-explorer.py",
        caption="Burr report of the real SICK StripGroove scan (550 profiles) with the "
                "three-region plan data/plans/stripgroove.yaml (left face poly2, groove floor and "
                "right face lines): the burr map, burr height over the scan in the house colour "
                "map (light = low, dark = high), region limits dashed. The burrs found sit at the "
                "scan's ends, where the part's edges round off; the full report (fit overlays, "
                "residual plots, CSV tables) is in the folder of the same name.")
def fig90_report_stripgroove(out=None, stride=1):
    """Burr report of the real SICK StripGroove scan with the three-region plan
    ``data/plans/stripgroove.yaml`` (left face, groove floor, right face)."""

    scan = read_scan(data_file("sick", "StripGroove_image_9.json"))
    plan = load_plan(data_file("plans", "stripgroove.yaml"))
    return _report(scan, plan, out, "fig90_report_stripgroove",
                   "Burr report: SICK StripGroove (real scan)", stride=stride)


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


@figure("fig91_report_fork", test_params={"step": 4.0}, paper=None, notebook="07-scan-explorer.py",
        caption="Burr report of the simulated bicycle-fork scan with the plan data/plans/fork.yaml "
                "(flanks poly3, parting-line crest poly4): the flash along the parting line, its "
                "height in the house colour map, and the 30 mm stretch without flash. The full "
                "report is in the folder of the same name.")
def fig91_report_fork(out=None, stride=1, step=1.0):
    """Burr report of the simulated bicycle-fork scan (the paper's case study, Sec. 3) with the
    plan ``data/plans/fork.yaml`` (flanks poly3, parting-line crest poly4)."""

    scan, _ = fork_scan(step=step)
    plan = load_plan(data_file("plans", "fork.yaml"))
    return _report(scan, plan, out, "fig91_report_fork",
                   "Burr report: bicycle fork (simulated scan, flash on the parting line)",
                   stride=stride)
