"""From burrs to a robot program (issue 15): the simulated removal along the robot path.

One seeded run of :func:`deburr_lab.studies.robot.fork_flash_case`: flash on 24 mm of the fork's
parting line, scanned, fitted section by section, cut by the flank placement; the figure is the
dexel map of the burr before and after the path (:func:`deburr_lab.robot.removal.plot_removal`).
"""
from pathlib import Path

from deburr_lab.figures import figure, save_png
from deburr_lab.paths import figures_dir
from deburr_lab.robot.removal import plot_removal
from deburr_lab.studies.robot import fork_flash_case

__all__ = ["fig15_robot_removal"]


@figure("fig15_robot_removal", paper=None, notebook=None)
def fig15_robot_removal(out=None, start=100.0, stop=130.0, rng=0):
    """Fork flash before and after the simulated cut along the exported robot path."""
    case = fork_flash_case(start=start, stop=stop, rng=rng)
    s = case.summary()
    title = (f"fork flash, flank cutter, {s['rows']} path rows; max penetration "
             f"{1e3 * s['max_penetration_mm']:.1f} um (tol {1e3 * s['gouge_tol_mm']:.0f} um)")
    folder = figures_dir() if out is None else Path(out)
    return [save_png(plot_removal(case.removal, title=title), folder / "fig15_robot_removal.png")]
