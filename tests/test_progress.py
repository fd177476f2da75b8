"""Progress lines off a terminal (per 10 % or 30 s), bars on one, and the closing summary line."""
import io
import re

import numpy as np
import pytest

from deburr_lab.cli import main
from deburr_lab.io import write_scan_npz
from deburr_lab.progress import (
    LINE_SECONDS,
    Reporter,
    Summary,
    collect_summaries,
    progress_bar,
    progress_iter,
)
from deburr_lab.sim.synthetic import make_sweep, to_scan


class Clock:
    def __init__(self, step):
        self.t, self.step = 0.0, step

    def __call__(self):
        self.t += self.step
        return self.t


def _lines(total, step, updates=None):
    out = io.StringIO()
    rep = Reporter("scan", stream=out, terminal=False, clock=Clock(step))
    with rep.bar(total) as bar:
        for _ in range(total if updates is None else updates):
            bar.update(1)
    return out.getvalue().splitlines()


def test_a_line_per_tenth_of_the_work():
    lines = _lines(550, step=0.001)
    assert len(lines) == 10
    assert lines[0].startswith("deburr-lab scan: 55/550 profiles (10 %)")
    assert lines[-1].startswith("deburr-lab scan: 550/550 profiles (100 %)")


def test_a_line_per_30_seconds_when_the_work_is_slow():
    # 1000 items, 31 s each: a line after every item, far more often than every 10 %
    lines = _lines(1000, step=LINE_SECONDS + 1, updates=5)
    assert [line.split(":")[1].split()[0] for line in lines] == ["1/1000", "2/1000", "3/1000",
                                                                 "4/1000", "5/1000"]


def test_quiet_and_terminal_modes():
    out = io.StringIO()
    rep = Reporter("scan", quiet=True, stream=out, terminal=False)
    with rep.bar(10) as bar:
        bar.update(10)
    assert rep.finish(Summary(10, 10, 0, float("nan"), 0.1)) and out.getvalue() == ""
    term = Reporter("scan", stream=out, terminal=True)
    with term.bar(10) as bar:        # tqdm draws with carriage returns, not lines
        bar.update(10)
    assert "\r" in out.getvalue() and "0/10 [" in out.getvalue() and "\n" not in out.getvalue()


def test_summary_line_wording():
    assert Summary(550, 548, 19, 1.3149, 1.04).line() == \
        "550 profiles, 548 fitted, 19 burrs, max 1.31 mm, 1.0 s"
    assert Summary(1, 1, 1, 0.2, 0.04).line() == "1 profile, 1 fitted, 1 burr, max 0.20 mm, 0.0 s"
    assert Summary(3, 0, 0, float("nan"), 2.0).line() == "3 profiles, 0 fitted, 0 burrs, 2.0 s"


def test_summaries_are_collected_even_when_quiet():
    with collect_summaries() as outer:
        with collect_summaries() as inner:
            Reporter("x", quiet=True).finish(Summary(1, 1, 0, float("nan"), 0.0))
        Reporter("x", quiet=True).finish("not a summary")
    assert len(inner) == 1 and len(outer) == 1


def test_library_defaults_stay_silent_off_a_terminal(capsys):
    for progress in (None, False):
        with progress_bar(progress, 50, min_total=20) as bar:
            bar.update(50)
    assert list(progress_iter(None, range(3), 3)) == [0, 1, 2]
    assert capsys.readouterr().err == ""


@pytest.fixture(scope="module")
def sweep_npz(tmp_path_factory):
    path = tmp_path_factory.mktemp("p") / "sweep.npz"
    write_scan_npz(to_scan(make_sweep("poly2", 30, rng=3, n_points=300, width=12.0, burrs=1)),
                   path)
    return path


@pytest.mark.parametrize("fmt", ["json", "npz"])
def test_scan_command_reports_progress_and_its_summary(sweep_npz, tmp_path, capsys, fmt):
    """Off a terminal, scan --json (per-profile engine) prints a line per 10 % of the profiles;
    the summary's numbers are those of the output (30 profiles, one planted burr each)."""
    out = tmp_path / f"o.{fmt}"
    assert main(["scan", str(sweep_npz), "--model", "poly2", f"--{fmt}", str(out)]) == 0
    lines = capsys.readouterr().err.splitlines()
    assert re.fullmatch(r"30 profiles, 30 fitted, 30 burrs, max 0\.\d\d mm, \d+\.\d s", lines[-1])
    if fmt == "json":
        assert [line.split(": ")[1].split()[0] for line in lines[:-1]] == \
            [f"{3 * k}/30" for k in range(1, 11)]
    else:
        arrays = np.load(out)
        assert int(arrays["n_burrs"].sum()) == 30
    assert main(["scan", str(sweep_npz), "--model", "poly2", f"--{fmt}", str(out), "-q"]) == 0
    assert capsys.readouterr().err == ""
