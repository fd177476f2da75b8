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
