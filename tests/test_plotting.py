import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from deburr_lab import selection
from deburr_lab.selection.select import format_cell
from deburr_lab.sim import synthetic
from deburr_lab.viz import plotting


def test_selection_table_shows_every_candidate_and_the_choice():
    prof = synthetic.make_profile("circle", rng=3)
    sel = selection.select_model(prof.points, exhaustive=True)
    fig, ax = plt.subplots()
    table = plotting.plot_selection_table(sel, ax=ax, columns=("name", "r2", "accepted"))
    cells = table.get_celld()
    names = [cells[(i + 1, 0)].get_text().get_text() for i in range(len(sel.table))]
    assert names == [row["name"] for row in sel.table]
    accepted = [cells[(i + 1, 2)].get_text().get_text() for i in range(len(sel.table))]
    assert accepted.count("yes") == 1 and names[accepted.index("yes")] == sel.name == "circle"
    plt.close(fig)


def test_format_cell():
    assert format_cell(True) == "yes"
    assert format_cell(float("nan")) == "-"
    assert format_cell(0.123456, digits=3) == "0.123"
    assert format_cell(np.bool_(False)) == "no"


def test_residual_plot_limits_ignore_a_few_strays():
    """Issue 13: three reflections 37 mm off do not autoscale the residual plot; they are drawn at
    the view's lower edge and counted, and the unit stays µm."""
    from deburr_lab.models import Line

    x = np.linspace(0.0, 10.0, 1000)
    z = np.random.default_rng(0).normal(0.0, 0.005, x.size)
    z[[100, 500, 900]] = -37.0
    fig, ax = plt.subplots()
    out = plotting.plot_residuals(np.column_stack([x, z]), Line(np.pi / 2, 0.0), ax=ax,
                                  noise=0.005)
    lo, hi = ax.get_ylim()
    assert out["unit"] == "µm" and (lo, hi) == out["limits"]
    assert -40.0 < lo < -10.0 and 10.0 < hi < 40.0          # ~ +-3 sigma padded, in µm
    assert out["beyond"] == (3, 0)
    edge = [ln for ln in ax.lines if ln.get_marker() == "v"]
    assert len(edge) == 1 and len(edge[0].get_xdata()) == 3
    plt.close(fig)
