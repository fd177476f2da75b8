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
from deburr_lab.viz.style import format_length

__all__ = ["fig15_robot_removal"]


@figure("fig15_robot_removal", paper="Fig. 12 (the cut, as burr volume)", notebook=None,
        tolerance=3.0,
        caption="The simulated removal along the exported robot path (issue 15): flash on 24 mm "
                "of the fork's parting line, scanned, fitted section by section and cut by the "
                "6 mm cutter in flank placement. Left, the burr's thickness before the cut, "
                "unrolled along its centre line (dexels of the burr volume); right, what the "
                "path leaves, on the same colour scale (the house burr-height map: light = thin, "
                "dark = thick; blank below 1 µm). The title gives the path's largest penetration "
                "of the nominal surface against the gouge tolerance.")
def fig15_robot_removal(out=None, start=100.0, stop=130.0, rng=0):
    """Fork flash before and after the simulated cut along the exported robot path."""
    case = fork_flash_case(start=start, stop=stop, rng=rng)
    s = case.summary()
    title = (f"fork flash, {s['rows']} path rows, penetration ≤ "
             f"{format_length(s['max_penetration_mm'], unit='µm')} "
             f"(tolerance {format_length(s['gouge_tol_mm'])})")
    folder = figures_dir() if out is None else Path(out)
    return [save_png(plot_removal(case.removal, title=title), folder / "fig15_robot_removal.png")]
